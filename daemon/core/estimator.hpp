// SPDX-License-Identifier: BSD-3-Clause
//
// Estimator: one phone session's fusion of VIO, UWB ranges and the magnetometer into its pose
// in the building's frame (paper §IV). Owns a particle filter (fixed-point in production,
// double as the reference) and everything around it: VIO motion accumulation and jump
// detection, initialization from the first ranges, the outlier gate, heading measurements from
// the magnetic map, the status machine (initializing / converging / tracking / lost) with
// recovery, the pose output and the session's map contributions.
//
// Pure core: no I/O, no clock. Inputs must arrive in time order (each carries its time);
// the caller (replay, session) merges streams. Online: the state after an input depends only on
// inputs up to it. noexcept.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/magmap.hpp"
#include "core/particle_filter.hpp"

namespace lodestone
{

enum class PoseStatus : std::uint8_t {
	initializing = 0,
	converging = 1,
	tracking = 2,
	lost = 3
};
const char *pose_status_name(PoseStatus s);

enum class Scalar {
	fixed,
	dbl
};

struct BeaconPos {
	std::uint32_t id;
	double x, y, z; ///< [m] F_BEAC
};

/// ARKit/ARCore tracking state (proto TrackingState).
enum class Tracking : std::uint8_t {
	not_available = 0,
	limited = 1,
	normal = 2
};

struct VioInput {
	double t;              ///< [s] the session's clock
	double px, py, pz;     ///< [m] F_AR, z up
	double qw, qx, qy, qz; ///< rotation F_DEV -> F_AR
	Tracking tracking = Tracking::normal;
};

struct MagInput {
	double t;          ///< [s]
	double bx, by, bz; ///< [µT] F_DEV
	bool calibrated = true;
	/// What the platform's calibration subtracted (uncalibrated − calibrated) [µT] F_DEV,
	/// when the source reports both: it tells a device and its calibration state apart, so
	/// a map's device calibration is applied only to the state it was fitted under.
	double platform_bias[3] = {0, 0, 0};
	bool has_platform_bias = false;
};

struct RangeInput {
	double t; ///< [s]
	std::uint32_t beacon;
	double range_m;   ///< as measured (the configured bias is subtracted inside)
	double nlos = -1; ///< 0..1 hint from receive diagnostics, < 0 unknown
	std::uint32_t seq = 0;
};

struct PoseOutput {
	double t = 0;
	double x = 0, y = 0, z = 0;    ///< device in F_BEAC [m]
	double theta = 0;              ///< θ_AR→BEAC [rad]
	double tx = 0, ty = 0, tz = 0; ///< T_AR→BEAC [m] (Eq. 1)
	double scale = 1;
	double sigma_xy = 0; ///< sqrt(var x + var y) [m]
	double sigma_z = 0;
	double sigma_theta = 0; ///< circular standard deviation [rad]
	PoseStatus status = PoseStatus::initializing;
	std::uint32_t range_seq = 0; ///< newest range folded in
};

struct EstimatorConfig {
	std::size_t particles = 10000;
	std::uint64_t seed = 1;
	Scalar scalar = Scalar::fixed;
	double range_bias_m = 0.20; ///< subtracted from every range (antenna delays)
	double range_min_m = 0.0, range_max_m = 30.0; ///< outside: garbage, counted
	pf::RangeModel range{}; ///< LOS/unknown class; NLOS classes derive from it
	double nlos_class_prob[3] = {0.30, 0.40,
				     0.50}; ///< π_n for NLOS hints 0.25-0.5, -0.75, more
	bool use_nlos_hint = true;
	pf::HeightModel height{};
	int height_every = 2; ///< apply the height prior on every n-th range update
	pf::HeadingModel heading{};
	pf::ProcessModel process{};
	double scale_prior_mean = 1.0 / 0.98; ///< paper §III: VIO reads 0.98 of true distance
	double scale_prior_sigma = 0.05;
	double ess_threshold = 0.50;     ///< resample below this fraction of N
	double diffuse_interval_s = 1.0; ///< process noise at least this often [s]
	int resample_every = 0;          ///< resample after this many updates regardless (0: off)
	double regularization = 0.55;    ///< kernel bandwidth, fraction of the cloud's spread
	double vio_jump_m = 0.25;        ///< a single VIO step longer than this is a jump
	/// A VIO session restart keeps θ, turned by the frames' difference that the attitude
	/// before and after it gives, when the two samples are at most this far apart [s] (0:
	/// never; θ starts over)
	double vio_reset_max_gap_s = 0.5;
	double vio_reset_heading_sigma_deg = 2.0; ///< the carried θ's added uncertainty
	double gate_sigmas = 4.0;                 ///< outlier gate, in combined σ
	double gate_min_m = 0.6;
	int gate_reopen = 6;            ///< consecutive rejections that reopen the gate
	double tracking_sigma_xy = 0.5; ///< status thresholds
	double tracking_sigma_theta_deg = 10;
	double lost_likelihood = 0.05; ///< marginal likelihood counted as a miss
	int lost_misses = 12;          ///< misses among the last 16 applied ranges -> lost
	// Augmented MCL (Thrun, Burgard & Fox, Probabilistic Robotics, §8.3.5): when the short-term
	// average of the measurement likelihood drops below the long-term one, a share
	// 1 − fast/slow of the particles get a fresh heading (their positions, which ranges pin
	// down, stay). A wrong θ — after an AR session restart, a misleading map — heals in seconds.
	double inject_fast = 0.1;
	double inject_slow = 0.01;
	double inject_ratio = 0.5; ///< inject only below this fast/slow ratio
	double inject_max = 0.10;
	double map_uniform_share = 0.10; ///< share of θ drawn uniformly even where a map exists
	double map_min_confidence = 0.15;
	/// Once the cloud is first this narrow after a (re)initialization, still converging, every
	/// particle's heading is drawn again from the map where it is (Eq. 4; 0: never) [m]
	double map_redraw_sigma_xy = 1.0;
	double mag_period_s = 0.25; ///< heading measurement cadence
	double mag_move_m = 0.3;    ///< ... and only after moving this far (a new cell)
	/// While the cloud is wider than this, each particle reads the map where it is (the map at
	/// the mean is not the map at the phone); narrower, one lookup at the mean serves all.
	double mag_each_sigma_xy = 1.0;
	double mag_sigma_deg = 4; ///< magnetometer direction noise in F_AR
	/// A heading measurement from one lookup at the cloud's mean also carries the map's own
	/// variation over where the phone may be: the RMS of the map's answers at this many σ_xy
	/// either side of the mean in x and y, about its answer at the mean, is added to its σ
	/// (0: not; for a field whose direction changes by g rad/m, 1 adds g σ_xy / √2, the spread
	/// of the direction over an isotropic position error of that σ_xy).
	double map_position_spread = 1;
	/// Magnetometer samples taken while the phone turns faster than this are skipped. Even
	/// rotated with the attitude at their own time, fast turns make them worse heading
	/// measurements on the recordings: with 100 rad/s (none skipped) cic/0 from the other half
	/// gets 69% against 75% (test/eval/heading_eval.py).
	double mag_max_rotation_rad_s = 3.0;
	/// Rotate each magnetometer sample with the attitude at its own time (interpolated or
	/// extrapolated at constant rate from the two latest VIO attitudes), not the latest one.
	bool mag_attitude_interpolate = true;
	/// The magnetometer's clock against VIO's: a sample stamped t was taken at the attitude
	/// VIO stamps t + this [s], a per-device calibration. On the slam3d iPhone the field holds
	/// stillest in F_AR while the phone turns at +20..+30 ms, but heading acquisition does not
	/// improve with it (cic/0 74% vs 75%, scott/0 93% vs 97% from the other half), so 0.
	double mag_time_offset_s = 0;
	/// The device's residual hard iron [µT] F_DEV, subtracted from every calibrated sample:
	/// a per-device calibration (fit_hard_iron on its map observations; map build fits it
	/// per trace and applies it in later passes). 0: none.
	double mag_hard_iron_ut[3] = {0, 0, 0};
	/// Apply the map's device calibration (MagMap::calibrations) whose platform bias is
	/// within mag_calibration_match_ut of the session's (median of its first samples).
	bool mag_map_calibration = true;
	/// A session whose platform bias matches none of the map's calibrations for its device
	/// takes the mean of its device's calibrations in other states (MagMap::mean_calibration)
	/// rather than none: what a platform's recalibration leaves of a phone's residual.
	bool mag_calibration_fallback = true;
	/// The uncertainty of a fallback's residual [µT]: it widens such a session's heading
	/// measurements by that much of the horizontal field. The slam3d iPhone's residuals in two
	/// platform states, a month apart, are 2.5 µT apart.
	double mag_fallback_sigma_ut = 2.5;
	/// The session's device ("ID" or "ID:N"): only its own calibrations and those fitted for no
	/// particular device apply (empty: any; not a config key, the session sets it).
	std::string mag_device;
	double mag_calibration_match_ut = 5;
	double contribute_sigma_theta_deg = 8; ///< map contributions need this converged
	double contribute_sigma_xy = 0.35;
	/// Map contributions are rotated into F_BEAC with θ averaged over the last this many
	/// seconds of converged estimates (an exponential average), not the instantaneous θ:
	/// θ_AR→BEAC drifts only with VIO's yaw (σθ√t: ~1.5° in 10 s), while the estimate swings
	/// by several degrees with NLOS ranges, and a cloud's σθ can collapse below those swings,
	/// so the σθ gate alone lets them into the map. 0: instantaneous θ.
	double contribute_theta_smooth_s = 10;
	/// ... restarted after a gap in contributions this long [s] or a jump this large [deg]
	double contribute_theta_gap_s = 2;
	double contribute_theta_jump_deg = 15;
};

/// Counters of what the estimator saw and skipped (bad input is counted, never fatal).
struct EstimatorCounters {
	std::uint64_t vio = 0, vio_backwards = 0, vio_jumps = 0, vio_resets = 0;
	/// restarts across which θ was carried (the rest started it over)
	std::uint64_t vio_resets_carried = 0;
	std::uint64_t ranges = 0, ranges_garbage = 0, ranges_unknown_beacon = 0, ranges_gated = 0,
		      ranges_applied = 0, ranges_backwards = 0;
	std::uint64_t mag = 0, mag_rejected = 0, mag_windows_disturbed = 0, heading_updates = 0,
		      heading_no_map = 0, mag_map_calibrated = 0;
	/// of mag_map_calibrated, by the mean of the device's other calibration states (how many
	/// were averaged: mag_calibration_fallback_of)
	std::uint64_t mag_map_calibrated_fallback = 0, mag_calibration_fallback_of = 0;
	std::uint64_t resamples = 0, reinits = 0, gate_reopens = 0, injected = 0;
	std::uint64_t heading_redraws = 0; ///< whole clouds' headings drawn again once placed
	/// Σ ln of each applied range's marginal likelihood under the cloud (relative to its range
	/// model's peak; a range no particle could explain counts ln 1e-300): the fit's evidence.
	/// On one recording and seed, a setting such as range_bias_m under which the ranges are
	/// likelier is the better model of them (gated ranges are not in it: compare with the gate
	/// open, as test/eval/range_bias_profile.py does).
	double range_log_likelihood = 0;
	/// Ranges applied while tracking, and of them those after which the cloud's mean stood
	/// within kHeightEdgeM of the height band's top or bottom (or past it): the ranges holding
	/// the phone against the prior. Mostly at the top, the ranges read short (range_bias_m too
	/// large, daemon/core/README.md "Which range bias the ranges support") or the phone is
	/// carried higher than the band.
	std::uint64_t ranges_tracking = 0, ranges_height_top = 0, ranges_height_bottom = 0;
	static constexpr double kHeightEdgeM = 0.1;
};

/**
 * A line for the logs when the ranges held the phone against the height band for most of a
 * session's tracked ranges (over half of at least 100), naming what to check; empty otherwise.
 */
std::string height_edge_note(const EstimatorCounters &c, const pf::HeightModel &h);

/**
 * What a session's input held and what the estimator made of it, for the log line at its end:
 * ranges (applied, gated, garbage, unknown beacon, out of order), VIO (jumps, AR restarts and
 * across how many θ was carried, out of order), magnetometer samples (rejected, disturbed
 * windows), resamplings, re-initializations, gate reopenings. One line, no newline.
 */
std::string input_summary(const EstimatorCounters &c);

class Estimator
{
      public:
	/**
	 * @param beacons  the beacon map. Precondition: not empty, ids unique.
	 * @param map      magnetic map for heading (may be null); must outlive the estimator and
	 *                 not change during a call (the service swaps maps between calls)
	 */
	Estimator(const EstimatorConfig &cfg, const std::vector<BeaconPos> &beacons,
		  const MagMap *map);
	~Estimator();
	Estimator(Estimator &&) noexcept;
	Estimator &operator=(Estimator &&) noexcept;

	void on_vio(const VioInput &v) noexcept;
	void on_mag(const MagInput &m) noexcept;
	void on_range(const RangeInput &r) noexcept;

	/// Replace the map (between inputs). May be null.
	void set_map(const MagMap *map) noexcept;

	/// The pose at the time of the newest input.
	PoseOutput pose() const noexcept;
	PoseStatus status() const noexcept;
	const EstimatorCounters &counters() const noexcept;

	/// Map observations this session produced while converged since the last call.
	std::vector<MagObservation> take_contributions();

	/// The platform calibration state of this session's magnetometer (MagInput's platform
	/// bias, the median of its first samples) into @p pb. @return false until it is known.
	bool platform_bias(double pb[3]) const noexcept;
	/// The device calibration's hard iron applied to every sample (the map's, matched by
	/// platform bias; zero when none matched), on top of mag_hard_iron_*_ut. Map
	/// observations carry the field with both removed.
	void applied_calibration(double b[3]) const noexcept;

	/// Bytes per particle of the filter state.
	std::size_t bytes_per_particle() const noexcept;

	struct Impl;

      private:
	std::unique_ptr<Impl> impl_;
};

/// Rotate @p v (F_DEV) into F_AR by the unit quaternion (w, x, y, z). Deterministic.
void quat_rotate(double w, double x, double y, double z, const double v[3], double out[3]);

/// The attitude at time @p t from two attitudes q0 (time t0) and q1 (t1 > t0), unit quaternions
/// (w, x, y, z): the rotation q1 q0⁻¹ taken at constant rate, slerp for t in [t0, t1] and
/// extrapolation beyond t1, by at most @p max_f periods (before t0 it stops at q0). Deterministic.
void attitude_at(const double q0[4], double t0, const double q1[4], double t1, double t,
		 double max_f, double out[4]);

} // namespace lodestone
