// Writes a BROAD trial (../shared/data/broad, HDF5) as a recording CSV with the trial's one IMU in both
// IMU columns, decimated by 3 (block mean, 95.2 Hz), to try elbow-replay's per-IMU input checks on a
// real sensor (docs/replay.md, "Input checks"). Not part of the build; compile and run:
//   g++ -std=c++20 -O2 -Itools/broad/include -Icore/include -I/usr/include/eigen3 \
//       -I/usr/include/hdf5/serial scripts/broad_to_recording.cpp build/host-release/tools/libelbowcal_broad.a \
//       build/host-release/core/libelbowcal_core.a -L/usr/lib/x86_64-linux-gnu/hdf5/serial -lhdf5 -o /tmp/b2r
//   /tmp/b2r ../shared/data/broad/02_undisturbed_slow_rotation_B.hdf5 > /tmp/broad02.csv
#include <cstdio>
#include <string>

#include "elbowcal/broad/trial.hpp"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: broad_to_recording TRIAL.hdf5 > OUT.csv\n");
    return 2;
  }
  elbowcal::broad::Trial raw;
  std::string error;
  if (!elbowcal::broad::read_trial(argv[1], raw, error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 1;
  }
  const elbowcal::broad::Trial trial = elbowcal::broad::decimate(raw, 3);
  const double dt = 3.0 / raw.sampling_rate_hz;
  std::printf("# BROAD trial %s (CC-BY-4.0), one IMU in both columns, decimated by 3\n", trial.name.c_str());
  std::printf("t,gyr1_x,gyr1_y,gyr1_z,acc1_x,acc1_y,acc1_z,gyr2_x,gyr2_y,gyr2_z,acc2_x,acc2_y,acc2_z\n");
  for (std::size_t i = 0; i < trial.size(); ++i) {
    const auto& g = trial.gyr_rad_s[i];
    const auto& a = trial.acc_m_s2[i];
    std::printf("%.6f", static_cast<double>(i) * dt);
    for (int k = 0; k < 2; ++k) {
      std::printf(",%.9g,%.9g,%.9g,%.9g,%.9g,%.9g", g.x(), g.y(), g.z(), a.x(), a.y(), a.z());
    }
    std::printf("\n");
  }
  return 0;
}
