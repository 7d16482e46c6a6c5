// Refits the analytic gating model (imaging/gating.hpp) to the measured profile samples of docs/GATED.md
// (3–100 m) and prints the numbers stored as GatingConfig::defaults(), their RMS error and the crossovers of
// the brightest slice. Usage: fit_gating_profiles [rect|gauss]
#include <cstdio>
#include <cstring>

#include <gatedrccb/imaging/gating_fit.hpp>

int main(int argc, char** argv) {
  using namespace gatedrccb::imaging;
  const bool gauss = argc > 1 && std::strcmp(argv[1], "gauss") == 0;
  const GatingFit fit = fit_gating_defaults(gauss ? PulseShape::gaussian : PulseShape::rectangular);
  std::printf("pulse shape: %s\n", gauss ? "gaussian" : "rectangular");
  for (int k = 0; k < 3; ++k) {
    const GateSlice& s = fit.config.slices[size_t(k)];
    std::printf("slice %d: amplitude %.9g DN*m^2 (= %.9g normalised), delay %.9g m, gate %.9g m, pulse %.9g m, "
                "RMS %.2f DN\n",
                k, s.amplitude / kDnToUnit, s.amplitude, s.delay_m, s.gate_m, s.pulse_m, fit.rms_dn[size_t(k)]);
  }
  std::printf("RMS over all samples: %.3f DN\n", fit.rms_dn_all);
  int n = 0;
  const auto xs = brightest_crossovers(fit.config, n);
  for (int i = 0; i < n; ++i) std::printf("brightest slice %d -> %d at %.2f m\n", xs[size_t(i)].from, xs[size_t(i)].to, xs[size_t(i)].z);
  for (double z : {3.0, 10.0, 20.0, 50.0, 74.0, 100.0, 150.0, 200.0, 250.0})
    std::printf("z %6.1f  C(DN) %9.2f %9.2f %9.2f\n", z, gating_profile(fit.config, 0, z) / kDnToUnit,
                gating_profile(fit.config, 1, z) / kDnToUnit, gating_profile(fit.config, 2, z) / kDnToUnit);
  return 0;
}
