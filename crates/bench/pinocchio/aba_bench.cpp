// Pinocchio's articulated-body algorithm (aba) on robots/panda.urdf: median ns per call, and the
// median ns of one "plant tick" (4 RK4 sub-steps = 16 aba calls plus the state arithmetic).
// Built and run by scripts/bench-dynamics.sh; not part of the Cargo build.
//
// One source, two programs, because the prebuilt Pinocchio libraries (PyPI libpinocchio) are
// compiled for the baseline x86-64 ISA: their Eigen types are laid out for 16-byte alignment,
// while -march=native (AVX) code lays them out for 32 or 64. Passing a Model between the two
// would break. So:
//   -DABA_BENCH_PARSE  (baseline flags, linked with libpinocchio_parsers): parse the URDF with
//                      Pinocchio's own parser, pinocchio::urdf::buildModel, and write the Model
//                      to a text archive (layout-independent, doubles round-trip exactly);
//   default            (-O3 -march=native, header-only Pinocchio, so aba is compiled here for
//                      this CPU): read that archive, time aba.
//
// No allocation in the timed loops: Data, the random states and every RK4 vector are
// allocated before timing; malloc is counted (interposed below) and the count is printed.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "pinocchio/algorithm/aba.hpp"
#include "pinocchio/multibody.hpp"
#include "pinocchio/serialization.hpp"

// aba at one fixed state, printed by both programs so the script can check that the model
// survived the archive and that the native build computes what the prebuilt library computes.
template <typename Model, typename Data>
void print_check(const Model& model, Data& data) {
  Eigen::VectorXd q = 0.5 * (model.lowerPositionLimit + model.upperPositionLimit);
  Eigen::VectorXd v = Eigen::VectorXd::Constant(model.nv, 0.5);
  Eigen::VectorXd tau = 0.1 * model.effortLimit;
  const Eigen::VectorXd& a = pinocchio::aba(model, data, q, v, tau);
  std::printf("check aba:");
  for (int i = 0; i < model.nv; ++i) std::printf(" %.17g", a[i]);
  std::printf("\n");
}

#ifdef ABA_BENCH_PARSE

#include "pinocchio/parsers/urdf.hpp"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s ROBOT.urdf MODEL.txt\n", argv[0]);
    return 2;
  }
  pinocchio::Model model;
  pinocchio::urdf::buildModel(std::string(argv[1]), model);
  model.saveToText(argv[2]);
  pinocchio::Data data(model);
  print_check(model, data);
  std::printf("parsed %s: %s, nq = %d, nv = %d, %d joints (with the universe)\n", argv[1], model.name.c_str(),
              model.nq, model.nv, model.njoints);
  return 0;
}

#else  // the benchmark

// Count heap allocations (every path of Eigen, std::vector and operator new ends in malloc).
static unsigned long g_mallocs = 0;
extern "C" void* __libc_malloc(size_t);
extern "C" void* __libc_calloc(size_t, size_t);
extern "C" void* __libc_realloc(void*, size_t);
extern "C" void* malloc(size_t n) {
  ++g_mallocs;
  return __libc_malloc(n);
}
extern "C" void* calloc(size_t n, size_t m) {
  ++g_mallocs;
  return __libc_calloc(n, m);
}
extern "C" void* realloc(void* p, size_t n) {
  ++g_mallocs;
  return __libc_realloc(p, n);
}

using Clock = std::chrono::steady_clock;
using Vec = Eigen::VectorXd;

static double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s MODEL.txt [BATCHES] [CALLS_PER_BATCH]\n", argv[0]);
    return 2;
  }
  const int batches = argc > 2 ? std::atoi(argv[2]) : 21;
  const int calls = argc > 3 ? std::atoi(argv[3]) : 100000;
  const int ticks = calls / 16;  // the same number of aba calls per plant-tick batch

  pinocchio::Model model;
  model.loadFromText(argv[1]);
  pinocchio::Data data(model);
  const int n = model.nv;

  // Random states, generated before timing: q uniform in the limits, qd in [-2, 2],
  // tau in [-0.5, 0.5] x effort.
  const int K = 1024;
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Vec> Q(K, Vec(model.nq)), QD(K, Vec(n)), TAU(K, Vec(n));
  for (int k = 0; k < K; ++k)
    for (int i = 0; i < n; ++i) {
      const double lo = model.lowerPositionLimit[i], hi = model.upperPositionLimit[i];
      Q[k][i] = lo + (hi - lo) * u(rng);
      QD[k][i] = -2.0 + 4.0 * u(rng);
      TAU[k][i] = (u(rng) - 0.5) * model.effortLimit[i];
    }

  // RK4 buffers for the plant tick (dt = 1/500 s, 4 sub-steps of h = dt/4).
  const double h = 1.0 / 500.0 / 4.0;
  Vec q(n), v(n), qt(n), vt(n), k1q(n), k2q(n), k3q(n), k4q(n), k1v(n), k2v(n), k3v(n), k4v(n);
  auto f = [&](const Vec& qq, const Vec& vv, const Vec& tau, Vec& dq, Vec& dv) {
    dq = vv;
    dv = pinocchio::aba(model, data, qq, vv, tau);
  };
  auto tick = [&](const Vec& tau) {
    for (int s = 0; s < 4; ++s) {
      f(q, v, tau, k1q, k1v);
      qt = q + (0.5 * h) * k1q;
      vt = v + (0.5 * h) * k1v;
      f(qt, vt, tau, k2q, k2v);
      qt = q + (0.5 * h) * k2q;
      vt = v + (0.5 * h) * k2v;
      f(qt, vt, tau, k3q, k3v);
      qt = q + h * k3q;
      vt = v + h * k3v;
      f(qt, vt, tau, k4q, k4v);
      q += (h / 6.0) * (k1q + 2.0 * k2q + 2.0 * k3q + k4q);
      v += (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
    }
  };

  double sink = 0.0;
  // Warm-up.
  for (int i = 0; i < calls; ++i) sink += pinocchio::aba(model, data, Q[i & (K - 1)], QD[i & (K - 1)], TAU[i & (K - 1)])[0];

  std::vector<double> aba_ns, tick_ns;
  aba_ns.reserve(batches);
  tick_ns.reserve(batches);
  const unsigned long mallocs_before = g_mallocs;
  for (int b = 0; b < batches; ++b) {
    auto t0 = Clock::now();
    for (int i = 0; i < calls; ++i) {
      const int k = i & (K - 1);
      sink += pinocchio::aba(model, data, Q[k], QD[k], TAU[k])[0];
    }
    auto t1 = Clock::now();
    aba_ns.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / calls);
  }
  for (int b = 0; b < batches; ++b) {
    auto t0 = Clock::now();
    for (int i = 0; i < ticks; ++i) {
      const int k = i & (K - 1);
      q = Q[k];
      v = QD[k];
      tick(TAU[k]);
      sink += q[0] + v[0];
    }
    auto t1 = Clock::now();
    tick_ns.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / ticks);
  }
  const unsigned long mallocs = g_mallocs - mallocs_before;

  std::printf("model %s: nq = %d, nv = %d\n", model.name.c_str(), model.nq, model.nv);
  print_check(model, data);
  std::printf("aba:        median %.1f ns per call   (min %.1f, max %.1f; %d batches of %d calls)\n", median(aba_ns),
              *std::min_element(aba_ns.begin(), aba_ns.end()), *std::max_element(aba_ns.begin(), aba_ns.end()),
              batches, calls);
  std::printf("plant tick: median %.1f ns per tick   (min %.1f, max %.1f; %d batches of %d ticks; "
              "4 RK4 sub-steps = 16 aba calls + Eigen state arithmetic)\n",
              median(tick_ns), *std::min_element(tick_ns.begin(), tick_ns.end()),
              *std::max_element(tick_ns.begin(), tick_ns.end()), batches, ticks);
  std::printf("heap allocations in the timed loops: %lu\n", mallocs);
  std::printf("(checksum %.6g)\n", sink);
  return mallocs == 0 ? 0 : 1;
}

#endif
