// Diagnostic (not built by CMake): the forearm orientation filter's tilt error against the
// simulator's truth, with and without the lever-arm compensation (lever_arm.hpp), and the fitted
// lever arm. Tilt is compared at the step midpoint of the filter (the instant its gyro sample
// describes) against the truth at the time stamp. Build against a host-release tree:
//
//   g++ -O2 -std=c++20 -DEIGEN_DONT_VECTORIZE -ffp-contract=off -Icore/include -Isim/include
//       -isystem /usr/include/eigen3 scripts/diag_forearm_tilt.cpp -o /tmp/diag_forearm_tilt
//       build/host-release/sim/libelbowcal_sim.a build/host-release/core/libelbowcal_core.a
//   (one command line; the defines must match the libraries' or the structs' layouts differ)
//   /tmp/diag_forearm_tilt SEED SPEED DURATION_S [RIDGE]
//
// Seed 4 at speed 2: raw tilt 1.8-3.5 deg in the first 3.5 s of motion; compensated RMS 0.67 vs
// 0.87 deg over the run, lever arm |o| = 0.20 m after ~1 s of motion.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include "elbowcal/sim/arm_simulator.hpp"
#include "elbowcal/orientation_filter.hpp"
#include "elbowcal/lever_arm.hpp"
using namespace elbowcal;
static double angd(const Vec3& u, const Vec3& v) { return std::atan2(u.cross(v).norm(), std::abs(u.dot(v))) * 57.29577951308232; }
int main(int argc, char** argv){
  sim::SimParams p; p.seed = std::strtoull(argv[1],nullptr,10); p.duration_s = std::atof(argv[3]);
  p.mag_enabled=false; p.motion.speed = std::atof(argv[2]);
  LeverArmParams lp; if(argc>4) lp.ridge = std::atof(argv[4]);
  sim::ArmSimulator sm(p); OrientationFilterParams fp;
  OrientationFilter<double> f(fp,0.01), c(fp,0.01); LeverArmCompensator L(lp, 0.01);
  sim::SimSample ss; int n=0; Quat pf, pc; bool hv=false; double sf=0, sc=0; int cnt=0;
  while(sm.next(ss)){
    Vec3 up = c.orientation().conjugate()*Vec3::UnitZ();
    Vec3 ac = L.compensate(ss.imu.fore.gyr_rad_s - c.gyro_bias_rad_s(), ss.imu.fore.acc_m_s2, up);
    f.update(ss.imu.fore.gyr_rad_s, ss.imu.fore.acc_m_s2); c.update(ss.imu.fore.gyr_rad_s, ac);
    Quat qf=f.orientation(), qc=c.orientation(); if(!hv){pf=qf;pc=qc;hv=true;}
    auto mid=[](Quat a, Quat b){ if(a.dot(b)<0) b.coeffs()*=-1; Quat m; m.coeffs()=a.coeffs()+b.coeffs(); return m.normalized(); };
    Quat mf=mid(pf,qf), mc=mid(pc,qc); pf=qf; pc=qc;
    Vec3 tz = ss.truth.fore.orientation.conjugate()*Vec3::UnitZ();
    double ef = angd(mf.conjugate()*Vec3::UnitZ(), tz), ec = angd(mc.conjugate()*Vec3::UnitZ(), tz);
    if(!ss.truth.resting){ sf+=ef*ef; sc+=ec*ec; ++cnt; }
    if(++n%100==0) std::printf("%.1f tilt raw %.3f comp %.3f lever %.3f %.3f %.3f |%.3f|\n", ss.imu.t_s, ef, ec, L.lever_m().x(), L.lever_m().y(), L.lever_m().z(), L.lever_m().norm());
  }
  std::printf("rms tilt after onset raw %.3f comp %.3f\n", std::sqrt(sf/cnt), std::sqrt(sc/cnt));
}
