// Times Pinocchio's dynamics algorithms on one URDF, on the same seeded random states as armctl's peer
// benchmark (bench/peers), and prints one JSON object of median nanoseconds per call.
//
// Usage: pinocchio_timing ROBOT_NAME URDF_FILE FRAME_NAME
// Built by scripts/peers/bench_peers.sh against the headers and libraries of the `pin` wheel.
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

namespace {

// The generator of bench/peers/benches/peers.rs: a 64-bit LCG, top 53 bits mapped to [-1, 1).
struct Lcg {
  std::uint64_t s = 7;
  double next() {
    s = s * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(s >> 11) / static_cast<double>(1ULL << 53) * 2.0 - 1.0;
  }
};

struct State {
  Eigen::VectorXd q, v, a;
};

std::vector<State> states(int n) {
  Lcg rng;
  std::vector<State> out(64);
  for (auto &st : out) {
    st.q.resize(n);
    st.v.resize(n);
    st.a.resize(n);
    for (int i = 0; i < n; ++i) st.q[i] = 3.0 * rng.next();
    for (int i = 0; i < n; ++i) st.v[i] = 2.0 * rng.next();
    for (int i = 0; i < n; ++i) st.a[i] = 2.0 * rng.next();
  }
  return out;
}

volatile double sink = 0.0;

// Median over `samples` batches of the wall time per call; each batch runs long enough (about 2 ms) that the clock
// resolution does not matter. `f(k)` runs the algorithm on state k and returns one number of its result.
template <class F> double median_ns(F f) {
  using clock = std::chrono::steady_clock;
  std::size_t k = 0;
  auto run = [&](std::size_t iters) {
    double acc = 0.0;
    for (std::size_t i = 0; i < iters; ++i) {
      k = (k + 1) % 64;
      acc += f(k);
    }
    sink = sink + acc;
  };
  std::size_t iters = 1;
  for (;;) {  // warm up and size the batch
    auto t0 = clock::now();
    run(iters);
    double dt = std::chrono::duration<double>(clock::now() - t0).count();
    if (dt > 2e-3) break;
    iters *= 2;
  }
  std::vector<double> per_call;
  for (int s = 0; s < 41; ++s) {
    auto t0 = clock::now();
    run(iters);
    double dt = std::chrono::duration<double, std::nano>(clock::now() - t0).count();
    per_call.push_back(dt / static_cast<double>(iters));
  }
  std::nth_element(per_call.begin(), per_call.begin() + per_call.size() / 2, per_call.end());
  return per_call[per_call.size() / 2];
}

}  // namespace

int main(int argc, char **argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s ROBOT_NAME URDF_FILE FRAME_NAME\n", argv[0]);
    return 2;
  }
  pinocchio::Model model;
  pinocchio::urdf::buildModel(argv[2], model);
  model.gravity.linear(Eigen::Vector3d(0.0, 0.0, -9.81));
  pinocchio::Data data(model);
  if (!model.existFrame(argv[3])) {
    std::fprintf(stderr, "no frame %s in %s\n", argv[3], argv[2]);
    return 2;
  }
  const auto frame = model.getFrameId(argv[3]);
  const int n = model.nv;
  const auto all = states(n);
  Eigen::MatrixXd jac = Eigen::MatrixXd::Zero(6, n);

  const double rnea = median_ns([&](std::size_t k) {
    return pinocchio::rnea(model, data, all[k].q, all[k].v, all[k].a)[0];
  });
  const double crba = median_ns([&](std::size_t k) {
    return pinocchio::crba(model, data, all[k].q)(0, 0);
  });
  const double aba = median_ns([&](std::size_t k) {
    return pinocchio::aba(model, data, all[k].q, all[k].v, all[k].a)[0];
  });
  const double gravity = median_ns([&](std::size_t k) {
    return pinocchio::computeGeneralizedGravity(model, data, all[k].q)[0];
  });
  const double nle = median_ns([&](std::size_t k) {
    return pinocchio::nonLinearEffects(model, data, all[k].q, all[k].v)[0];
  });
  const double coriolis = median_ns([&](std::size_t k) {
    return pinocchio::computeCoriolisMatrix(model, data, all[k].q, all[k].v)(0, 0);
  });
  const double jacobian = median_ns([&](std::size_t k) {
    pinocchio::computeFrameJacobian(model, data, all[k].q, frame, pinocchio::LOCAL_WORLD_ALIGNED, jac);
    return jac(0, 0);
  });
  std::printf(
      "{\"robot\": \"%s\", \"nv\": %d, \"ns_per_call\": {\"rnea\": %.1f, \"crba\": %.1f, \"aba\": %.1f, "
      "\"gravity\": %.1f, \"nle\": %.1f, \"coriolis\": %.1f, \"jacobian\": %.1f}}\n",
      argv[1], n, rnea, crba, aba, gravity, nle, coriolis, jacobian);
  return 0;
}
