// Diagnostic (not built by CMake): runs elbow-sim's simulator in process through the tracker in 6d
// and prints, per tick, the truth the recording cannot carry: the true heading offset delta between
// the two orientation filters' frames (the difference of their heading errors against the
// simulator's true orientations), next to the estimator's window and published delta, the window
// and output axis errors, delta's rating and information, and the formal std-devs.
// Convention: R(1<-2) = R1^T Rz(delta) R2 with the filters' R1, R2, so delta_true = h1 - h2, h_i the
// yaw of R_i,filter R_i,true^T. Build against a host-release tree (same defines as the libraries):
//
//   g++ -O2 -std=c++20 -DEIGEN_DONT_VECTORIZE -ffp-contract=off -Icore/include -Isim/include
//       -isystem /usr/include/eigen3 scripts/diag6d_truth.cpp -o /tmp/diag6d_truth
//       build/host-release/sim/libelbowcal_sim.a build/host-release/core/libelbowcal_core.a
//   (one command line)
//   /tmp/diag6d_truth SEED DURATION_S > /tmp/truth.csv
//
// (The in-process samples are not rounded to the recording's digits, so figures differ slightly
// from elbow-replay on the written recording.)
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include "elbowcal/sim/arm_simulator.hpp"
#include "elbowcal/tracker.hpp"
using namespace elbowcal;
static double yaw_of(const Mat3& e) { return std::atan2(e(1, 0) - e(0, 1), e(0, 0) + e(1, 1)); }
static double ang(const Vec3& u, const Vec3& v) { return std::atan2(u.cross(v).norm(), std::abs(u.dot(v))) * 57.29577951308232; }
static double wrap(double x) { while (x > 180) x -= 360; while (x <= -180) x += 360; return x; }
int main(int argc, char** argv) {
  sim::SimParams p;
  p.seed = argc > 1 ? std::strtoull(argv[1], nullptr, 10) : 3;
  p.duration_s = argc > 2 ? std::atof(argv[2]) : 40;
  p.mag_enabled = false;
  sim::ArmSimulator s(p);
  TrackerParams tp;
  tp.heading = HeadingMode::imu_6d;
  ElbowTracker tr(tp);
  const Vec3 at = s.flexion_axis_imu1(), bt = s.pronation_axis_imu2();
  std::printf("t,state,hold,flex_true,pro_true,flex,pro,carry,ea_out,eb_out,ea_est,eb_est,d_out,d_win,d_true,rating,info,dstd,astd,bstd,alpha_true_deg,alpha_est_deg,d_true_rest\n");
  sim::SimSample ss;
  double d_true_rest = 0;
  while (s.next(ss)) {
    TrackerOutput o = tr.tick(ss.imu);
    const auto& est = tr.axis_estimator();
    const Mat3 r1t = ss.truth.upper.orientation.toRotationMatrix(), r2t = ss.truth.fore.orientation.toRotationMatrix();
    const Mat3 r1f = tr.filter_upper().orientation().toRotationMatrix(), r2f = tr.filter_fore().orientation().toRotationMatrix();
    const double h1 = yaw_of(r1f * r1t.transpose()), h2 = yaw_of(r2f * r2t.transpose());
    const double dtrue = wrap((h1 - h2) * 57.29577951308232);
    if (ss.truth.resting) d_true_rest = dtrue;
    const Mat3 rrel = r1t.transpose() * r2t;
    const double alpha_t = std::acos(std::clamp(at.dot(rrel * bt), -1.0, 1.0)) * 57.29577951308232;
    const Vec3 ae = est.flexion_axis(), be = est.pronation_axis();
    const double alpha_e = std::acos(std::clamp(std::abs(ae.dot(rrel * be)), -1.0, 1.0)) * 57.29577951308232;
    std::printf("%.2f,%d,%d,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f\n",
                ss.imu.t_s, (int)o.state, (int)o.hold, ss.truth.flexion_true_deg, ss.truth.pronation_true_deg,
                o.angles_valid ? o.flexion_deg : NAN, o.angles_valid ? o.pronation_deg : NAN, o.angles_valid ? o.carrying_deg : NAN,
                o.axes_valid ? ang(o.flexion_axis_upper, at) : NAN, o.axes_valid ? ang(o.pronation_axis_fore, bt) : NAN,
                ang(ae, at), ang(be, bt), est.heading_offset_rad() * 57.29577951308232,
                est.heading_window_rad() * 57.29577951308232, dtrue, est.heading_rating(), est.heading_information_rad_s(),
                est.heading_std_deg(), est.flexion_axis_std_deg(), est.pronation_axis_std_deg(), alpha_t, 180 - alpha_e < alpha_e ? 180 - alpha_e : alpha_e, d_true_rest);
  }
}
