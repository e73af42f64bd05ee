// crane3d: the model concept. Every algorithm (both integration back ends, step and
// Stepper, the costs) is a template on a model type M that provides what this header
// lists; the seed's crane (CraneModel, model/crane.hpp) is the first such model and the
// default everywhere. docs/models.md says what adding a model takes.
//
// Required of M (checked by requireModel<M>() with one message per missing piece):
//   sizes        static constexpr int nx, nu, np, ny   state, input, parameter, sensor
//   types        Scalar, Params, Data (workspace with f, df_dx, df_du, df_dp as fixed-size
//                Eigen members), StateVector = Eigen::Matrix<Scalar, nx, 1> etc. are
//                derived here (StateOf<M>, ...)
//   evaluation   calc(d, x, u)                 d.f = F(x, u)
//                calcDiff(d, x, u)             d.df_dx, d.df_du, after calc at (x, u)
//                calcDiffParams(d, x, u)       d.df_dp, after calc at (x, u)
//                vectorJacobianProduct(d, x, u, w, w_x, w_u, w_p*)
//                                              w^T F_x, w^T F_u and (if w_p) w^T F_p,
//                                              after calc at (x, u)
//   checked      tryCalc / tryCalcDiff / tryCalcDiffParams(d, x, u) -> DomainStatus: never
//                NaN, an (x, u) outside the domain is reported with its values, no throw
//   sensors      sensor(x, H*) -> Eigen::Matrix<double, ny, 1>, y = h(x) and H = dh/dx
//                (throws DomainError outside the domain)
//   names        static stateNames(), inputNames(), sensorNames(), paramNames():
//                std::array<const char*, n> of the sizes above
//   params       params(), setParams(p), paramVector() -> Eigen::Matrix<double, np, 1>
//   identity     static constexpr const char* kName
// Optional (ModelTraits<M> supplies the default when absent):
//   kKinematicRows Q        F_r = x_{r+Q} for r < Q (positions then velocities): the
//                           tangents skip Q rows of every product (default 0)
//   kTranslationStates P    F does not read x_0..x_{P-1} (the crane's rail positions):
//                           those columns of dx+/dx are unit vectors (default 0)
//   Transcendentals, transcendentals(d), calcFrom(d, tr, x, u)
//                           values of a calc the discrete adjoint can reuse
//   marginStatus(d, margin) a solver-side margin on the domain (the crane: the rope's
//                           distance from the horizontal, SolverOptions::horizontal_margin)
#pragma once

#include <Eigen/Core>
#include <array>
#include <type_traits>
#include <utility>

#include "crane3d/model/errors.hpp"

namespace crane3d {

// A dynamic number of rows of C columns, row-major where Eigen allows it (a single column
// must be column-major; its memory is the same).
template <int C>
using RowsOf = Eigen::Matrix<double, Eigen::Dynamic, C, C == 1 ? Eigen::ColMajor : Eigen::RowMajor>;

template <class M>
using StateOf = Eigen::Matrix<double, M::nx, 1>;
template <class M>
using ControlOf = Eigen::Matrix<double, M::nu, 1>;
template <class M>
using ParamVectorOf = Eigen::Matrix<double, M::np, 1>;
template <class M>
using SensorOf = Eigen::Matrix<double, M::ny, 1>;
template <class M>
using StateMatrixOf = RowsOf<M::nx>;  // (N + 1) x nx: x(t_k) by rows
template <class M>
using ControlMatrixOf = RowsOf<M::nu>;  // N x nu: U_k by rows

namespace detail {
template <class M, class = void>
struct KinematicRowsOf : std::integral_constant<int, 0> {};
template <class M>
struct KinematicRowsOf<M, std::void_t<decltype(M::kKinematicRows)>>
    : std::integral_constant<int, M::kKinematicRows> {};
template <class M, class = void>
struct TranslationStatesOf : std::integral_constant<int, 0> {};
template <class M>
struct TranslationStatesOf<M, std::void_t<decltype(M::kTranslationStates)>>
    : std::integral_constant<int, M::kTranslationStates> {};
template <class M, class = void>
struct HasMargin : std::false_type {};
template <class M>
struct HasMargin<M, std::void_t<decltype(std::declval<const M&>().marginStatus(
                        std::declval<const typename M::Data&>(), 0.0))>> : std::true_type {};

template <class M, class = void>
struct HasCalc : std::false_type {};
template <class M>
struct HasCalc<M, std::void_t<decltype(std::declval<const M&>().calc(
                      std::declval<typename M::Data&>(), std::declval<const StateOf<M>&>(),
                      std::declval<const ControlOf<M>&>()))>> : std::true_type {};
template <class M, class = void>
struct HasCalcDiff : std::false_type {};
template <class M>
struct HasCalcDiff<M, std::void_t<decltype(std::declval<const M&>().calcDiff(
                          std::declval<typename M::Data&>(), std::declval<const StateOf<M>&>(),
                          std::declval<const ControlOf<M>&>()),
                                           std::declval<const M&>().calcDiffParams(
                                               std::declval<typename M::Data&>(),
                                               std::declval<const StateOf<M>&>(),
                                               std::declval<const ControlOf<M>&>()))>>
    : std::true_type {};
template <class M, class = void>
struct HasTryCalc : std::false_type {};
template <class M>
struct HasTryCalc<
    M, std::enable_if_t<std::is_same_v<
           decltype(std::declval<const M&>().tryCalc(std::declval<typename M::Data&>(),
                                                     std::declval<const StateOf<M>&>(),
                                                     std::declval<const ControlOf<M>&>())),
           DomainStatus>>> : std::true_type {};
template <class M, class = void>
struct HasVjp : std::false_type {};
template <class M>
struct HasVjp<M, std::void_t<decltype(std::declval<const M&>().vectorJacobianProduct(
                     std::declval<const typename M::Data&>(), std::declval<const StateOf<M>&>(),
                     std::declval<const ControlOf<M>&>(), std::declval<const StateOf<M>&>(),
                     std::declval<StateOf<M>&>(), std::declval<ControlOf<M>&>(),
                     std::declval<ParamVectorOf<M>*>()))>> : std::true_type {};
template <class M, class = void>
struct HasSensor : std::false_type {};
template <class M>
struct HasSensor<
    M, std::enable_if_t<std::is_same_v<
           decltype(std::declval<const M&>().sensor(
               std::declval<const StateOf<M>&>(),
               std::declval<Eigen::Matrix<double, M::ny, M::nx>*>())),
           SensorOf<M>>>> : std::true_type {};
template <class M, class = void>
struct HasNames : std::false_type {};
template <class M>
struct HasNames<
    M, std::enable_if_t<
           std::is_convertible_v<decltype(M::stateNames()), std::array<const char*, M::nx>> &&
           std::is_convertible_v<decltype(M::inputNames()), std::array<const char*, M::nu>> &&
           std::is_convertible_v<decltype(M::sensorNames()), std::array<const char*, M::ny>> &&
           std::is_convertible_v<decltype(M::paramNames()), std::array<const char*, M::np>>>>
    : std::true_type {};
template <class M, class = void>
struct HasParams : std::false_type {};
template <class M>
struct HasParams<
    M, std::enable_if_t<std::is_convertible_v<decltype(std::declval<const M&>().paramVector()),
                                              ParamVectorOf<M>>,
                        std::void_t<typename M::Params,
                                    decltype(std::declval<M&>().setParams(
                                        std::declval<const typename M::Params&>())),
                                    decltype(std::declval<const M&>().params())>>>
    : std::true_type {};
template <class M, class = void>
struct HasSizes : std::false_type {};
template <class M>
struct HasSizes<M, std::enable_if_t<(M::nx > 0 && M::nu > 0 && M::np >= 0 && M::ny > 0),
                                    std::void_t<typename M::Data, decltype(M::kName)>>>
    : std::true_type {};
}  // namespace detail

// The structure hints with their defaults.
template <class M>
struct ModelTraits {
  static constexpr int nx = M::nx, nu = M::nu, np = M::np, ny = M::ny;
  static constexpr int kinematic_rows = detail::KinematicRowsOf<M>::value;
  static constexpr int translation_states = detail::TranslationStatesOf<M>::value;
  static_assert(kinematic_rows == 0 || 2 * kinematic_rows == nx,
                "kKinematicRows: the state is positions then velocities (2 Q = nx)");
  static_assert(translation_states >= 0 && translation_states <= nx - kinematic_rows,
                "kTranslationStates: F may ignore only position states");
  static constexpr bool has_margin = detail::HasMargin<M>::value;
};

// Every requirement above, each with its own message: instantiate in a model's header
// (static_assert(requireModel<MyModel>())) to see what is missing there.
template <class M>
constexpr bool requireModel() {
  static_assert(detail::HasSizes<M>::value,
                "model: static constexpr int nx, nu, np, ny (> 0; np >= 0), a Data type and "
                "kName");
  if constexpr (detail::HasSizes<M>::value) {
    static_assert(detail::HasCalc<M>::value, "model: calc(Data&, x, u)");
    static_assert(detail::HasCalcDiff<M>::value,
                  "model: calcDiff(Data&, x, u) and calcDiffParams(Data&, x, u)");
    static_assert(detail::HasTryCalc<M>::value, "model: tryCalc(Data&, x, u) -> DomainStatus");
    static_assert(detail::HasVjp<M>::value,
                  "model: vectorJacobianProduct(const Data&, x, u, w, w_x, w_u, w_p*)");
    static_assert(detail::HasSensor<M>::value,
                  "model: sensor(x, Eigen::Matrix<double, ny, nx>* H) -> Eigen::Matrix<double, "
                  "ny, 1>");
    static_assert(detail::HasNames<M>::value,
                  "model: static stateNames(), inputNames(), sensorNames(), paramNames() as "
                  "std::array<const char*, n>");
    static_assert(detail::HasParams<M>::value,
                  "model: a Params type, params(), setParams(const Params&), paramVector()");
    return detail::HasCalc<M>::value && detail::HasCalcDiff<M>::value &&
           detail::HasTryCalc<M>::value && detail::HasVjp<M>::value &&
           detail::HasSensor<M>::value && detail::HasNames<M>::value &&
           detail::HasParams<M>::value;
  }
  return false;
}

namespace detail {
// The model's own solver-side margin, or none.
template <class M>
DomainStatus marginStatus(const M& model, const typename M::Data& d, double margin) noexcept {
  if constexpr (ModelTraits<M>::has_margin) {
    return model.marginStatus(d, margin);
  } else {
    (void)model;
    (void)d;
    (void)margin;
    return DomainStatus{};
  }
}
}  // namespace detail

}  // namespace crane3d
