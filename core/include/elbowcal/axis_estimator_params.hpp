// Parameters of JointAxisEstimator: what R(1<-2)'s heading is, the gates, the step control and the
// convergence rule. Units in the names; defaults are the values used on 100 Hz data.
#pragma once

#include <cstdint>

namespace elbowcal {

/// What R(1<-2)'s heading is: R(1<-2) = R1^T Rz(delta) R2, Rz about the common vertical.
enum class AxisHeadingMode : uint8_t {
  fixed,      ///< delta = 0: trust the filters' headings (9D)
  estimated,  ///< delta estimated with the axes from the joint constraint (6D, disturbed field)
};
const char* to_string(AxisHeadingMode m);

/// Tuning of the estimator. Units in the names; defaults are the values used on 100 Hz data.
struct JointAxisEstimatorParams {
  AxisHeadingMode heading_mode = AxisHeadingMode::fixed;  ///< default fixed (delta = 0)
  /// Heading only: the published offset follows the window estimate through a first-order low
  /// pass with this time constant [s]; default 1.0. (The window estimate itself lags a drift by
  /// about half the window.)
  double heading_time_constant_s = 1.0;
  /// Heading only: the published offset snaps to the window estimate when they differ by more than
  /// this [deg]; default 20. A drift never moves the window estimate that far in one step, a
  /// resolved start-up ambiguity or a restart does (the filter would otherwise lag it by seconds).
  double heading_snap_deg = 20.0;
  double sample_rate_hz = 100.0;  ///< tick rate, for the time constant [Hz]; default 100
  /// Heading only: information rate of delta, 1 / sqrt(n (J^T J)^-1_dd), below which delta is held
  /// (axes near vertical, heading unobservable) [rad/s per rad]; default 0.15.
  double min_heading_information_rad_s = 0.15;
  /// Heading only: once converged, the axes (constant in their sensors) get a prior worth this many
  /// windows of the information they had at convergence [windows]; default 3, 0 disables. Without
  /// it a window whose motion leaves delta only weakly observable lets delta and the flexion axis
  /// trade off (both wrong by several degrees); with it that window determines delta given the axes.
  double axis_prior_windows = 3.0;
  /// Heading only: the prior's mean follows the accepted axes through a low pass on the sphere with
  /// this time constant [s]; default 30.
  double axis_prior_time_constant_s = 30.0;
  /// Heading only: the prior joins the system after this long of updating steps since convergence
  /// (its mean meanwhile is the running mean of the axes) [s]; default 5 (one window at M = 500).
  double axis_prior_delay_s = 5.0;
  /// Heading only: starting offsets per axis pair, spread evenly over the circle (2: 0 and pi,
  /// resolving the ambiguity at start-up) [1..2]; default 2.
  int num_heading_starts = 2;
  /// Samples in the window before the first step [samples]; default 100 (1 s at 100 Hz).
  int min_samples = 100;
  /// |w_r| below this counts as a still sample [rad/s]; default 0.1 (5.7 deg/s).
  double rest_rate_rad_s = 0.1;
  /// This many newest samples all still: freeze (at_rest) [samples]; default 25 (0.25 s).
  int rest_hold_samples = 25;
  /// Fewer moving samples than this in the window: at_rest [samples]; default 50.
  int min_moving_samples = 50;
  /// Excitation gate: RMS relative rate orthogonal to the dominant rotation direction, required in
  /// both the IMU1 and the IMU2 frame (one DoF only gives ~0 in both) [rad/s]; default 0.15.
  double min_minor_rate_rad_s = 0.15;
  /// Information gate, only once converged (it protects a converged estimate from a window whose
  /// motion no longer determines an axis): the information rate of an axis is
  /// 1 / sqrt(n * trace of its 2x2 block of (J^T J)^-1), the RMS residual one radian of that axis's
  /// error would cause [rad/s]. A step needs both rates above max(min_information_rate_rad_s,
  /// information_hold_fraction * reference), the reference being the rate when convergence was
  /// declared, raised by larger rates and relaxed over information_reference_steps.
  double min_information_rate_rad_s = 0.03;  ///< absolute floor [rad/s]; default 0.03
  double information_hold_fraction = 0.3;    ///< relative floor [1]; default 0.3
  int information_reference_steps = 3000;    ///< relaxation of the reference [steps]; default 3000
  /// |a x R b| below this is treated as degenerate: the residual's denominator is clamped there and
  /// the sample is counted as degenerate [1]; default 0.05 (a and R b within 2.9 deg).
  double degenerate_sin_min = 0.05;
  /// More degenerate samples than this fraction of the window: hold (degenerate_axes) [1]; 0.5.
  double degenerate_fraction_max = 0.5;
  /// Starting pairs tried at start-up and on a restart (axes e_x, e_y, e_z combined) [1..9]; 9.
  int num_starts = 9;
  /// Steps given to every start before the lowest-cost one is kept [steps]; default 12.
  int search_steps = 12;
  /// Successive halving of the search: each time every start has had another this many steps, only
  /// the lowest-cost third (rounded up) goes on [steps]; default 4, 0 disables. With 18 starts (6d)
  /// the search ends after 104 steps instead of 216, with 9 (9d) after 48 instead of 108.
  int search_prune_steps = 4;
  /// Restart the multi-start search when not converged after this many steps [steps]; 1500.
  int restart_after_steps = 1500;
  /// Sooner while the fit is bad (residual ratio over converged_residual_ratio_max): a search on the
  /// first seconds of motion can settle in a wrong basin [steps]; default 500.
  int restart_bad_fit_after_steps = 500;
  /// Restart the search after this many consecutive degenerate holds [ticks]; default 200.
  int restart_after_degenerate_ticks = 200;
  double lm_lambda_initial = 1e-2;  ///< initial LM damping, relative to diag(J^T J) [1]
  double lm_lambda_min = 1e-9;      ///< floor of the damping [1]
  double lm_lambda_max = 1e6;       ///< ceiling of the damping [1]
  double lm_lambda_down = 0.3;      ///< damping factor after an accepted step [1]
  double lm_lambda_up = 8.0;        ///< damping factor after a rejected step [1]
  /// Largest tangent-space step per axis and tick [rad]; default 0.5.
  double max_step_rad = 0.5;
  /// converged(): both formal axis std-devs below this [deg]; default 0.5.
  double converged_std_deg = 0.5;
  /// converged(), rigid mounts only (set_rigid_mounts): above this residual ratio the std-dev gate
  /// and its release grow in proportion to the ratio, up to converged_std_misfit_max_factor times
  /// [1]; default 0.05, 0 disables. The formal std-dev grows with the residual, and on a rigid mount
  /// a residual no motion removes is the joint's own misfit (play, a joint that is not quite two
  /// hinges): the axes are then as determined as that joint allows, and the quality reports the
  /// larger std-dev. A mount that wobbles also moves its sensor against the segment in ways the
  /// std-dev does not see (RING foam: confident rows 15-20 deg off), so it keeps the strict gate.
  double converged_std_misfit_ratio = 0.05;
  /// converged(): the largest such growth of the std-dev gate [1]; default 3.
  double converged_std_misfit_max_factor = 3.0;
  /// converged(): the accepted step moved each axis by less than this [deg]; default 0.1.
  double converged_step_deg = 0.1;
  /// converged(): RMS residual / RMS |w_r| below this (does the data fit a 2-DoF joint?) [1]; 0.2.
  double converged_residual_ratio_max = 0.2;
  /// converged(): the three conditions above held for this many consecutive steps [steps]; 50. The
  /// moving-sample requirement below is checked at the step itself: the hold runs meanwhile.
  int converged_hold_steps = 50;
  /// Heading estimated: moving samples the window must hold before convergence [samples], default
  /// 400 (4 s of the 5 s window at 100 Hz). With delta free, a window of 3 s of motion can fit a flexion axis
  /// 2.5 deg off with a formal std-dev below 0.1 deg (docs/accuracy.md); the converged axes' prior
  /// would then keep it. Capped at 4/5 of the window's capacity (a window shorter than 500 samples
  /// could otherwise never converge in 6D).
  int heading_converge_min_moving_samples = 400;
  /// Heading estimated, delta corroborated by an independent source (auto's start phase: the
  /// magnetometers agree with it, set_heading_corroborated()): moving samples needed instead
  /// [samples], default 150 (1.5 s at 100 Hz; the fixed-heading 9d window converges after about
  /// 2 s of motion). Capped at heading_converge_min_moving_samples' cap.
  int heading_corroborated_min_moving_samples = 150;
};

/// The parameters with every field brought into its valid range for a window of window_samples
/// and at most max_starts hypotheses (num_starts * num_heading_starts).
inline JointAxisEstimatorParams sanitised(JointAxisEstimatorParams p, int window_samples, int max_starts) {
  if (p.num_starts < 1) p.num_starts = 1;
  if (p.num_starts > max_starts) p.num_starts = max_starts;
  if (p.min_samples < 16) p.min_samples = 16;
  if (p.min_samples > window_samples) p.min_samples = window_samples;
  if (p.search_steps < 1) p.search_steps = 1;
  if (p.search_prune_steps < 0) p.search_prune_steps = 0;
  if (!(p.degenerate_sin_min > 1e-6)) p.degenerate_sin_min = 1e-6;
  if (p.num_heading_starts < 1) p.num_heading_starts = 1;
  if (p.num_heading_starts > 2) p.num_heading_starts = 2;
  if (p.heading_mode == AxisHeadingMode::fixed) p.num_heading_starts = 1;
  if (p.num_starts * p.num_heading_starts > max_starts) p.num_starts = max_starts / p.num_heading_starts;
  if (!(p.sample_rate_hz > 0.0)) p.sample_rate_hz = 100.0;
  if (!(p.heading_time_constant_s >= 0.0)) p.heading_time_constant_s = 0.0;
  if (!(p.heading_snap_deg > 0.0 && p.heading_snap_deg <= 180.0)) p.heading_snap_deg = 90.0;
  return p;
}

}  // namespace elbowcal
