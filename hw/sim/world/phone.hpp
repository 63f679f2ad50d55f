// SPDX-License-Identifier: BSD-3-Clause
//
// What a walker's phone and tag report: VIO poses with the paper's error model (§III), the
// magnetometer (noise and a residual hard-iron offset), and — at the measurement level — UWB
// ranges drawn from an error model fitted to the radio-level simulator (radio.hpp runs the
// real firmware on simulated DW1000s instead).
//
// VIO (per AR session, i.e. per app start):
//   F_AR has its origin where the session starts and a random rotation θ0 about z;
//   a displacement δ reads s·δ, s ~ N(scale_mean, scale_sigma²) for the session (§III:
//   N(0.98 δd, (0.05 δd)²)); the heading error δθ random-walks, N(0, δt σθ²), plus a gyro
//   scale error times each turn (§III: drift grows with turns); relocalization jumps move
//   the reported position by 0.3-1.2 m at Poisson times (Fig. 2d); tracking is "limited" for
//   the first moments. Truth θ_AR→BEAC(t) = θ0 + δθ(t), so X_BEAC = R(θ) X_AR / s + T.
//   The app's AR session restarts at Poisson times (ARKit starts over after it loses
//   tracking: scott/0 of the slam3d recordings does at 16.96 s): F_AR then has its origin
//   where the phone is and a new θ0, and δθ starts from zero.
// Magnetometer: B_DEV = S R_BEAC←DEV^T B(x, y, z) + hard-iron residual + white noise per axis,
//   S (soft iron and scale, near identity) and the hard-iron offset fixed in the device frame
//   per phone: what the phone's calibration leaves with the tag clipped on.
#pragma once

#include <cstdint>
#include <vector>

#include "field.hpp"
#include "walker.hpp"

namespace lodestone::world
{

struct VioSample {
	double t;              ///< [s]
	double px, py, pz;     ///< [m] F_AR, z up
	double qw, qx, qy, qz; ///< R_AR<-DEV
	bool limited;          ///< ARKit tracking state "limited"
};

struct MagSample {
	double t;
	double bx, by, bz; ///< [µT] F_DEV
};

struct RangeSample {
	double t;
	std::uint32_t beacon;
	double range_m;   ///< as the tag reports it (hardware bias included)
	double nlos_hint; ///< 0..1 from the first-path vs total power gap (APS006)
	std::uint32_t seq;
	double true_m; ///< the true distance at the exchange
	bool nlos;     ///< the link was obstructed (walls, pillars, the walker's body)
};

/// Truth of a session at one of its VIO samples.
struct SessionTruth {
	double t;
	double x, y, z; ///< [m] F_BEAC
	double theta;   ///< θ_AR→BEAC [rad]
};

struct PhoneHardware {
	Vec3 hard_iron_ut; ///< residual offset in F_DEV after the phone's calibration
	double soft[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}; ///< residual soft iron and scale
	double mag_rotation_rad = 0; ///< a badly calibrated magnetometer (fault scenarios)
	/// What the platform's own calibration subtracts (uncalibrated − calibrated) [µT] F_DEV:
	/// the phone's large offset, which the platform has estimated; hard_iron_ut is what its
	/// estimate missed. Fixed per phone here (a platform re-estimates it now and then).
	Vec3 platform_bias_ut;
};

struct PhoneSession {
	std::vector<VioSample> vio;
	std::vector<MagSample> mag;
	std::vector<SessionTruth> truth; ///< one per VIO sample
	double theta0 = 0, scale = 1;    ///< θ_AR→BEAC of the first F_AR, and the VIO scale
	int jumps = 0;
	/// times of the AR session's restarts: the first VIO sample of each new F_AR
	std::vector<double> restarts;

	/// Truth at time @p t (the sample at or before it).
	const SessionTruth &truth_at(double t) const noexcept;
};

/**
 * An AR session of the phone carried along @p walk from @p t0 to @p t1: its VIO and
 * magnetometer streams and the truth. Deterministic for @p seed.
 */
PhoneSession make_session(const Scenario &sc, const MagneticField &field, const Trajectory &walk,
			  const PhoneHardware &hw, double t0, double t1, std::uint64_t seed);

/**
 * Measurement-level UWB: DS-TWR error as a function of the link's path loss (free space at the
 * channel's centre frequency plus the obstructions' loss) — the offset the firmware's APS011
 * bias correction leaves and the noise around it, from a table; an obstructed link's positive
 * excess, lognormal with the obstructions' summed mean (the channel's NLOS model); the
 * exchange lost with a logistic probability in path loss. fitted() holds the table fitted to
 * the radio-level simulator (hw/sim/world/README.md says how it is regenerated); a test checks
 * the two fidelities agree.
 */
struct RangeModel {
	double loss0_db = 40, step_db = 5; ///< table abscissa: path loss L = loss0 + k·step
	std::vector<double> offset_m, std_m;
	double nlos_shape = 0.7;             ///< lognormal shape of the NLOS excess
	double l50_db = 100, width_db = 1.5; ///< P(exchange lost) = 1 / (1 + e^{-(L - l50)/w})
	double fp_gap_los_db = 1.5, fp_gap_nlos_db = 6.0, fp_gap_noise_db = 0.7;
	double fc_hz = 3993.6e6; ///< channel 2

	static RangeModel fitted();
	/// Free-space loss at @p d plus @p extra_db.
	double path_loss_db(double d, double extra_db) const noexcept;
	double offset(double loss_db) const noexcept;
	double stddev(double loss_db) const noexcept;
	double loss_prob(double loss_db) const noexcept;
};

/// APS006 NLOS indicator from the total minus first-path power gap: 0 at <= 6 dB, 1 at >= 10 dB
/// (the firmware's twr.c computes the same).
double nlos_hint_from_gap(double gap_db) noexcept;

/// Obstruction of the link from the phone (pose @p s) to @p b: the site's walls and pillars
/// plus the walker's own body when the beacon lies behind the camera's facing.
Obstruction phone_link(const Site &site, const TruthSample &s, const BeaconSpec &b) noexcept;

/**
 * Measurement-level ranges of the tag carried along @p walk from @p t0 to @p t1: exchange
 * attempts at the scenario's rate, round-robin over the beacons. Deterministic for @p seed.
 */
std::vector<RangeSample> measure_ranges(const Site &site, const Trajectory &walk,
					const RangeModel &model, double t0, double t1,
					std::uint64_t seed);

} // namespace lodestone::world
