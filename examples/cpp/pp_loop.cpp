// The pp controller in the shape of a ros2_control controller plugin (on_configure,
// on_activate, update, on_deactivate), on a fake actuator that integrates the paper's
// manipulator at 1 kHz for 100 s, compared with the Rust simulator (examples/c/run.sh):
//
//   pp_loop_cpp SETTINGS REFERENCE
//
// 1. frozen at the exported final weights, the input at each RK4 stage (as the simulator):
//    final state and samples within 1e-12 of the simulator's;
// 2. learning in update() (pp_controller_step: Euler, torque held over the period): no
//    failure over 100 s and final weights within 2e-2 of the simulator's learning run.
// Exit status 0 when both hold.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <new>
#include <string>
#include <vector>

extern "C" {
#include "plant.h"
}
#include "prescribed_embedded.h"

namespace {

constexpr double kPeriod = 1e-3;
constexpr long kSteps = 100000;

// What ros2_control's hardware interface would loan: state (position, velocity of two
// joints) and command (effort of two joints).
struct FakeHardware {
  double state[4] = {0.4, 1.1, 0.0, 0.0};
  double command[2] = {0.0, 0.0};
  void advance(double dt) { pp_plant_rk4(state, command, dt); }
};

std::vector<double> load(const std::string& path) {
  std::ifstream in(path);
  std::vector<double> v;
  double d;
  while (in >> d) v.push_back(d);
  return v;
}

double rel(const double* a, const double* b, std::size_t n) {
  double d = 0.0, nb = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    d += (a[i] - b[i]) * (a[i] - b[i]);
    nb += b[i] * b[i];
  }
  return nb > 0.0 ? std::sqrt(d / nb) : std::sqrt(d);
}

// The controller plugin: the storage is allocated once in on_configure, nothing after.
class PpControllerPlugin {
 public:
  bool on_configure(const std::vector<double>& settings, bool learning, bool final_weights) {
    std::size_t size = pp_controller_size(), align = pp_controller_align();
    storage_.reset(static_cast<unsigned char*>(::operator new(size, std::align_val_t(align))));
    PpErrorInfo e{};
    PpStatus s = pp_controller_init(storage_.get(), size, settings.data(), settings.size(), learning,
                                    final_weights, &ctrl_, &e);
    if (s != PP_STATUS_OK) {
      std::fprintf(stderr, "on_configure: %s (entry %lld, value %g)\n", pp_status_name(s),
                   static_cast<long long>(e.index), e.value);
      return false;
    }
    return true;
  }
  bool on_activate(FakeHardware* hw) {
    hw_ = hw;
    return hw_ != nullptr;
  }
  // update(time, period): read the state interfaces, one controller step, write the command.
  bool update(double time, double period) {
    double u[2];
    PpStatus s = pp_controller_step(ctrl_, time, hw_->state, period, u);
    if (s != PP_STATUS_OK) {
      PpErrorInfo e{};
      pp_controller_last_error(ctrl_, &e);
      std::fprintf(stderr, "update at t = %g s: %s (index %lld, value %g, bound %g)\n", time,
                   pp_status_name(s), static_cast<long long>(e.index), e.value, e.bound);
      hw_->command[0] = hw_->command[1] = 0.0;  // a safe command on failure
      return false;
    }
    hw_->command[0] = u[0];
    hw_->command[1] = u[1];
    return true;
  }
  bool on_deactivate() {
    if (hw_) hw_->command[0] = hw_->command[1] = 0.0;
    hw_ = nullptr;
    return true;
  }
  PpController* handle() const { return ctrl_; }

 private:
  struct Free {
    void operator()(unsigned char* p) const { ::operator delete(p, std::align_val_t(pp_controller_align())); }
  };
  std::unique_ptr<unsigned char, Free> storage_;
  PpController* ctrl_ = nullptr;
  FakeHardware* hw_ = nullptr;
};

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s SETTINGS REFERENCE\n", argv[0]);
    return 2;
  }
  std::vector<double> settings = load(argv[1]), ref = load(argv[2]);
  std::size_t n = ref.empty() ? 0 : static_cast<std::size_t>(ref[0]);
  if (settings.empty() || n == 0 || ref.size() != 1 + 4 + 12 + 4 + n) {
    std::fprintf(stderr, "could not read %s or %s\n", argv[1], argv[2]);
    return 2;
  }
  int bad = 0;
  {  // 1. frozen, the input at each RK4 stage
    PpControllerPlugin plugin;
    if (!plugin.on_configure(settings, false, true)) return 1;
    double x[4] = {0.4, 1.1, 0.0, 0.0}, samples[12];
    int k = 0;
    for (long i = 0; i < kSteps; ++i) {
      double t = i * kPeriod, h = kPeriod, k1[4], k2[4], k3[4], k4[4], s[4], u[2];
      int st = pp_controller_control(plugin.handle(), t, x, u);
      pp_plant_xdot(x, u, k1);
      for (int j = 0; j < 4; ++j) s[j] = x[j] + k1[j] * (0.5 * h);
      st |= pp_controller_control(plugin.handle(), t + 0.5 * h, s, u);
      pp_plant_xdot(s, u, k2);
      for (int j = 0; j < 4; ++j) s[j] = x[j] + k2[j] * (0.5 * h);
      st |= pp_controller_control(plugin.handle(), t + 0.5 * h, s, u);
      pp_plant_xdot(s, u, k3);
      for (int j = 0; j < 4; ++j) s[j] = x[j] + k3[j] * h;
      st |= pp_controller_control(plugin.handle(), (i + 1) * h, s, u);
      pp_plant_xdot(s, u, k4);
      if (st != PP_STATUS_OK) {
        std::fprintf(stderr, "frozen loop failed at t = %g\n", t);
        return 1;
      }
      for (int j = 0; j < 4; ++j) x[j] += (k1[j] + (k2[j] + k3[j]) * 2.0 + k4[j]) * (h / 6.0);
      if (i + 1 == 1000 || i + 1 == 10000 || i + 1 == 50000) {
        for (int j = 0; j < 4; ++j) samples[4 * k + j] = x[j];
        ++k;
      }
    }
    double d = rel(x, &ref[1], 4), ds = rel(samples, &ref[5], 12);
    std::printf("frozen (C++, input at each stage): final state %.3e, samples %.3e relative\n", d, ds);
    bad |= !(d <= 1e-12 && ds <= 1e-12);
  }
  {  // 2. learning in update(), on the fake actuator
    FakeHardware hw;
    PpControllerPlugin plugin;
    if (!plugin.on_configure(settings, true, false) || !plugin.on_activate(&hw)) return 1;
    for (long i = 0; i < kSteps; ++i) {
      if (!plugin.update(i * kPeriod, kPeriod)) return 1;
      hw.advance(kPeriod);
    }
    std::vector<double> w(n);
    pp_controller_weights(plugin.handle(), w.data(), n);
    plugin.on_deactivate();
    double dw = rel(w.data(), &ref[21], n);
    std::printf("robot  (C++ update(): Euler, torque held): 100 s without a failure, final weights %.3e relative\n", dw);
    bad |= !(dw <= 2e-2);
  }
  std::printf(bad ? "pp_loop (C++): MISMATCH\n" : "pp_loop (C++): both loops agree with the simulator\n");
  return bad;
}
