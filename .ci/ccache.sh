# Sourced by the build scripts. ccache, where installed (setup.sh installs it), as the
# compiler launcher (CMake reads it from the environment at a build directory's first
# configure): a rebuild of unchanged sources on the same machine is nearly free. Paths
# under the checkout are hashed relative to it, so another clone of the same sources hits
# the same cache entries.
if command -v ccache >/dev/null; then
  export CMAKE_CXX_COMPILER_LAUNCHER=ccache
  export CCACHE_BASEDIR="$PWD"
  export CCACHE_NOHASHDIR=1
fi
