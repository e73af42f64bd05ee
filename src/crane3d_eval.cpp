// crane3d_eval: evaluate the crane model at one state and print F and its Jacobians.
//
//   crane3d_eval                      built-in state (swinging load, cart under force)
//   crane3d_eval x1 ... x8 u1 u2      a state (31) and a control [N]
#include <cstdlib>
#include <iomanip>
#include <iostream>
#include <string>

#include "crane3d/crane3d.hpp"

namespace {

void usage(std::ostream& os) {
  os << "usage: crane3d_eval [x_M y_M alpha_x alpha_y xdot_M ydot_M alphadot_x alphadot_y u_x "
        "u_y]\n"
        "Evaluates the state equations F(x,u) of the lab crane and prints F, dF/dx, dF/du\n"
        "and dF/dp. Units: m, rad, m/s, rad/s, N.\n";
}

template <class M>
void print(const char* name, const M& m) {
  std::cout << name << " =\n" << m << "\n\n";
}

}  // namespace

int main(int argc, char** argv) {
  crane3d::State x;
  crane3d::Control u;
  x << 0.2, -0.1, 0.15, -0.08, 0.4, -0.25, 0.3, 0.5;
  u << 12.0, -6.0;
  if (argc == 2 && (std::string(argv[1]) == "-h" || std::string(argv[1]) == "--help")) {
    usage(std::cout);
    return 0;
  }
  if (argc != 1 && argc != 11) {
    usage(std::cerr);
    return 2;
  }
  for (int i = 1; i < argc; ++i) {
    char* end = nullptr;
    const double v = std::strtod(argv[i], &end);
    if (end == argv[i] || *end != '\0') {
      std::cerr << "crane3d_eval: not a number: '" << argv[i] << "'\n";
      return 2;
    }
    (i <= 8 ? x[i - 1] : u[i - 9]) = v;
  }

  const crane3d::CraneModel model;  // laboratory parameters
  crane3d::CraneData data;
  try {
    model.calcDiffChecked(data, x, u);
  } catch (const crane3d::DomainError& e) {
    std::cerr << "crane3d_eval: " << e.what() << "\n";
    return 1;
  }
  model.calcDiffParams(data, x, u);

  std::cout << std::setprecision(6);
  print("x", x.transpose());
  print("u", u.transpose());
  print("F(x,u)", data.f.transpose());
  print("dF/dx", data.df_dx);
  print("dF/du", data.df_du);
  std::cout << "dF/dp, columns:";
  for (const char* n : crane3d::paramNames()) std::cout << ' ' << n;
  std::cout << "\n";
  print("dF/dp", data.df_dp);
  return 0;
}
