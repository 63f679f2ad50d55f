// SPDX-License-Identifier: BSD-3-Clause
#include "core/estimator.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <utility>

namespace lodestone
{
namespace det = fx::det;

namespace
{

constexpr double kDeg = det::kPi / 180.0;
constexpr double kTwoPi = 2 * det::kPi;

using det::wrap_pi;

int popcount16(std::uint32_t v)
{
	int n = 0;
	for (; v; v &= v - 1) {
		n++;
	}
	return n;
}

} // namespace

const char *pose_status_name(PoseStatus s)
{
	switch (s) {
	case PoseStatus::initializing:
		return "initializing";
	case PoseStatus::converging:
		return "converging";
	case PoseStatus::tracking:
		return "tracking";
	case PoseStatus::lost:
		return "lost";
	}
	return "unknown";
}

void quat_rotate(double w, double x, double y, double z, const double v[3], double out[3])
{
	// v' = v + 2 w (q × v) + 2 q × (q × v), q = (x, y, z)
	const double tx = 2 * (y * v[2] - z * v[1]);
	const double ty = 2 * (z * v[0] - x * v[2]);
	const double tz = 2 * (x * v[1] - y * v[0]);
	out[0] = v[0] + w * tx + (y * tz - z * ty);
	out[1] = v[1] + w * ty + (z * tx - x * tz);
	out[2] = v[2] + w * tz + (x * ty - y * tx);
}

// q(t) = dq^f q1 with dq = q1 q0⁻¹ and f = (t − t1)/(t1 − t0). Magnetometer samples fall between
// VIO samples; while the phone turns at 3 rad/s a 15 ms-old attitude is 2.6° off, and the map's
// heading is read through it.
void attitude_at(const double q0[4], double t0, const double q1[4], double t1, double t,
		 double max_f, double out[4])
{
	out[0] = q1[0], out[1] = q1[1], out[2] = q1[2], out[3] = q1[3];
	if (!(t1 - t0 > 1e-4)) {
		return;
	}
	double f = (t - t1) / (t1 - t0);
	f = f < -1 ? -1 : (f > max_f ? max_f : f);
	// dq = q1 conj(q0), (w, x, y, z)
	double w = q1[0] * q0[0] + q1[1] * q0[1] + q1[2] * q0[2] + q1[3] * q0[3];
	double x = -q1[0] * q0[1] + q1[1] * q0[0] - q1[2] * q0[3] + q1[3] * q0[2];
	double y = -q1[0] * q0[2] + q1[1] * q0[3] + q1[2] * q0[0] - q1[3] * q0[1];
	double z = -q1[0] * q0[3] - q1[1] * q0[2] + q1[2] * q0[1] + q1[3] * q0[0];
	if (w < 0) { // the shorter way round
		w = -w, x = -x, y = -y, z = -z;
	}
	const double vn = det::sqrt(x * x + y * y + z * z);
	if (!(vn > 1e-9)) {
		return;
	}
	const double half = f * det::atan2(vn, w); // f × (rotation angle / 2)
	double sh = 0, ch = 0;
	det::sincos(half, sh, ch);
	const double ax = sh * x / vn, ay = sh * y / vn, az = sh * z / vn;
	// out = (ch, a) q1
	out[0] = ch * q1[0] - ax * q1[1] - ay * q1[2] - az * q1[3];
	out[1] = ch * q1[1] + ax * q1[0] + ay * q1[3] - az * q1[2];
	out[2] = ch * q1[2] - ax * q1[3] + ay * q1[0] + az * q1[1];
	out[3] = ch * q1[3] + ax * q1[2] - ay * q1[1] + az * q1[0];
}

// The per-arithmetic half: everything that touches particles.
template <class T> struct Core {
	pf::ParticleFilter<T> pf;

	Core(const EstimatorConfig &c, const std::vector<pf::RangeModel> &ranges)
	    : pf(c.particles, c.seed, c.process, ranges, c.height, c.heading)
	{
	}
};

struct Estimator::Impl {
	EstimatorConfig cfg;
	std::vector<BeaconPos> beacons;
	const MagMap *map = nullptr;
	std::unique_ptr<Core<pf::FixedTraits>> fixed;
	std::unique_ptr<Core<pf::DoubleTraits>> dbl;

	// VIO
	bool have_vio = false;
	VioInput vio{};
	double prev_q[4] = {1, 0, 0, 0}, prev_q_t = 0; // the attitude before vio's, for attitude_at
	bool have_prev_q = false;
	double mq[4] = {1, 0, 0, 0}; // the attitude of the magnetometer sample at hand (mag_q)
	double prev_vio_t = 0, rot_rate = 0; // [rad/s] from consecutive attitudes
	pf::Motion pending{};

	// magnetometer window
	double win_c = 0, win_s = 0, win_t0 = -1, win_mag = 0, win_inc = 0, win_h = 0;
	int win_n = 0;
	double phi_ar = 0, phi_t = -1e300; // last window's mean direction in F_AR
	double h_ar = 0;                   // ... and its mean horizontal field [µT]
	double last_heading_x = 1e300, last_heading_y = 1e300, last_heading_t = -1e300;
	// θ averaged over recent converged estimates, for map contributions
	double smooth_c = 0, smooth_s = 0, smooth_t = -1e300;
	int heading_repeats = 0;
	// the map's device calibration: decided on the median platform bias of the first
	// kCalSamples samples that report one
	static constexpr int kCalSamples = 9;
	double cal_pb[3][kCalSamples] = {};
	int cal_n = 0;
	bool cal_known = false, cal_decided = false, cal_applied = false, cal_fallback = false;
	double cal_b[3] = {0, 0, 0};
	double cal_med[3] = {0, 0, 0}; // the platform bias decided on

	// filter state
	bool initialized = false, ever_initialized = false;
	bool heading_redrawn = false; ///< since the last (re)initialization
	PoseStatus status = PoseStatus::initializing;
	pf::CloudStats st{};
	double sigma_xy = 0, sigma_z = 0, sigma_theta = det::kPi;
	double theta_cache = 0, theta_sin = 0, theta_cos = 1; // of the last statistics
	int since_full = 0;
	std::uint32_t misses = 0;
	int since_resample = 0;          // updates since the last resampling
	double w_fast = -1, w_slow = -1; // augmented-MCL likelihood averages
	int gate_global = 0;
	std::vector<int> gate_beacon;
	std::uint32_t range_seq = 0;
	double t_now = 0;
	EstimatorCounters counters{};
	std::vector<MagObservation> contributions;
	std::uint32_t session_tag = 0;

	Impl(const EstimatorConfig &c, const std::vector<BeaconPos> &b, const MagMap *m)
	    : cfg(c), beacons(b), map(m), gate_beacon(b.size(), 0)
	{
		LS_ENSURE(!b.empty(), "an estimator needs beacons");
		std::vector<pf::RangeModel> classes;
		// NLOS classes: unknown/LOS, then increasing NLOS probability (APS006 hint buckets).
		for (double pn : {c.range.nlos_prob, c.nlos_class_prob[0], c.nlos_class_prob[1],
				  c.nlos_class_prob[2]}) {
			pf::RangeModel r = c.range;
			r.nlos_prob = pn;
			classes.push_back(r);
		}
		if (c.scalar == Scalar::fixed) {
			fixed = std::make_unique<Core<pf::FixedTraits>>(c, classes);
		} else {
			dbl = std::make_unique<Core<pf::DoubleTraits>>(c, classes);
		}
		session_tag = static_cast<std::uint32_t>(c.seed * 2654435761u) | 1u;
	}

	template <class F> auto with(F &&f)
	{
		return fixed ? f(fixed->pf) : f(dbl->pf);
	}

	int beacon_index(std::uint32_t id) const
	{
		for (std::size_t i = 0; i < beacons.size(); i++) {
			if (beacons[i].id == id) {
				return static_cast<int>(i);
			}
		}
		return -1;
	}

	// ---- output helpers -----------------------------------------------------------------

	// Mean position now: the cloud's mean plus the pending VIO motion, rotated by the mean θ
	// and scaled by the mean s (the filter applies pending motion at the next range).
	// The mean of q Δ over the cloud is E[q] Δ: exact, not an approximation.
	void mean_now(double &x, double &y, double &z) const
	{
		x = st.mx + st.qa * pending.dx - st.qb * pending.dy;
		y = st.my + st.qb * pending.dx + st.qa * pending.dy;
		z = st.mz + pending.dz;
	}

	double theta_mean() const
	{
		return theta_cache;
	}

	void refresh_stats(bool full)
	{
		st = with([&](auto &p) { return full ? p.refresh_spread() : p.stats(); });
		sigma_theta = st.theta_sigma();
		theta_cache = st.theta();
		det::sincos(theta_cache, theta_sin, theta_cos);
		{
			sigma_xy = det::sqrt(st.vx + st.vy);
			sigma_z = det::sqrt(st.vz);
			since_full = 0;
		}
	}

	void update_status()
	{
		if (!initialized) {
			return;
		}
		const double sxy = cfg.tracking_sigma_xy, sth = cfg.tracking_sigma_theta_deg * kDeg;
		if (status != PoseStatus::tracking) {
			if (sigma_xy < sxy && sigma_theta < sth) {
				status = PoseStatus::tracking;
			} else {
				status = PoseStatus::converging;
			}
		} else if (sigma_xy > 2 * sxy || sigma_theta > 2 * sth) {
			status = PoseStatus::converging;
		}
	}

	// ---- initialization (paper §IV: position from ranges, θ from the map, Eq. 4) --------

	bool recent_phi() const
	{
		return t_now - phi_t < 1.0;
	}

	template <class P> void init_from_range(P &p, const BeaconPos &b, double r)
	{
		Rng &rng = p.rng();
		const auto &hm = cfg.height;
		double minx = b.x, maxx = b.x, miny = b.y, maxy = b.y;
		for (const auto &o : beacons) {
			minx = std::fmin(minx, o.x), maxx = std::fmax(maxx, o.x);
			miny = std::fmin(miny, o.y), maxy = std::fmax(maxy, o.y);
		}
		const double margin = 10.0;
		const bool use_map = map && recent_phi();
		for (std::size_t i = 0; i < p.size(); i++) {
			pf::ParticleD q{};
			for (int tries = 0; tries < 8; tries++) {
				q.z = hm.floor_z_m + hm.min_m +
				      rng.uniform() * (hm.max_m - hm.min_m);
				const double dz = q.z - b.z;
				const double rs = r + cfg.range.sigma_m * rng.gauss();
				const double rho2 = rs * rs - dz * dz;
				const double rho = rho2 > 0 ? det::sqrt(rho2) : 0.0;
				double s = 0, c = 0;
				det::sincos(rng.uniform() * kTwoPi, s, c);
				q.x = b.x + rho * c;
				q.y = b.y + rho * s;
				if (q.x > minx - margin && q.x < maxx + margin &&
				    q.y > miny - margin && q.y < maxy + margin) {
					break;
				}
			}
			q.theta = rng.uniform() * kTwoPi - det::kPi;
			if (use_map && rng.uniform() >= cfg.map_uniform_share) {
				const MagLookup l = map->lookup(q.x, q.y, cfg.map_min_confidence);
				if (l.ok && l.confidence >= cfg.map_min_confidence) {
					const double ms = mag_sigma();
					const double sig =
						det::sqrt(l.sigma_rad * l.sigma_rad + ms * ms);
					q.theta = wrap_pi(l.mean_rad - phi_ar +
							  sig * rng.gauss()); // Eq. 4
				}
			}
			q.s = cfg.scale_prior_mean + cfg.scale_prior_sigma * rng.gauss();
			p.set(i, q);
		}
		p.reset_weights();
	}

	// The magnetometer's σ in one heading measurement [rad]: its noise, and where the residual
	// hard iron removed is another platform state's (the fallback), that residual's own
	// uncertainty as an angle of the last window's horizontal field. It is a bias shared by
	// every sample, so it widens each measurement rather than averaging out.
	double mag_sigma() const
	{
		const double ms = cfg.mag_sigma_deg * kDeg;
		if (!cal_fallback || !(h_ar > 0)) {
			return ms;
		}
		const double e = cfg.mag_fallback_sigma_ut / h_ar;
		return det::sqrt(ms * ms + e * e);
	}

	// A heading for a fresh particle at (x, y): Eq. 4 from the map where it covers the spot
	// and the magnetometer is current, else uniform.
	double draw_heading(Rng &rng, double x, double y) const
	{
		double th = rng.uniform() * kTwoPi - det::kPi;
		if (map && recent_phi()) {
			const MagLookup l = map->lookup(x, y, cfg.map_min_confidence);
			if (l.ok && l.confidence >= cfg.map_min_confidence) {
				th = wrap_pi(l.mean_rad - phi_ar + l.sigma_rad * rng.gauss());
			}
		}
		return th;
	}

	void inject(double lik)
	{
		if (w_slow < 0) {
			w_slow = w_fast = lik;
			return;
		}
		w_slow += cfg.inject_slow * (lik - w_slow);
		w_fast += cfg.inject_fast * (lik - w_fast);
		// Only a clear, sustained drop injects: NLOS ranges make the likelihood noisy, and
		// every redrawn heading perturbs a good estimate.
		const double ratio = w_slow > 0 ? w_fast / w_slow : 1.0;
		double share = ratio < cfg.inject_ratio ? 1.0 - ratio / cfg.inject_ratio : 0.0;
		share = share > cfg.inject_max ? cfg.inject_max : share;
		if (share > 0.01) {
			const std::size_t k = with([&](auto &p) {
				Rng &rng = p.rng();
				return p.redraw_headings(share, [&](double x, double y) {
					return draw_heading(rng, x, y);
				});
			});
			counters.injected += k;
		}
	}

	// VIO restarted its session (a new F_AR): positions stay, θ and s start over.
	template <class P> void respread_heading(P &p)
	{
		Rng &rng = p.rng();
		const bool use_map = map && recent_phi();
		for (std::size_t i = 0; i < p.size(); i++) {
			pf::ParticleD q = p.get(i);
			q.theta = rng.uniform() * kTwoPi - det::kPi;
			if (use_map && rng.uniform() >= cfg.map_uniform_share) {
				const MagLookup l = map->lookup(q.x, q.y, cfg.map_min_confidence);
				if (l.ok && l.confidence >= cfg.map_min_confidence) {
					q.theta = wrap_pi(l.mean_rad - phi_ar +
							  l.sigma_rad * rng.gauss());
				}
			}
			q.s = cfg.scale_prior_mean + cfg.scale_prior_sigma * rng.gauss();
			p.set(i, q);
		}
	}

	/**
	 * A new F_AR (VIO's session restarted) while the phone kept its attitude. Both frames are
	 * gravity-aligned, so they differ by a turn a about z, and the device's attitude in each
	 * gives it: R_old<-new = R_old<-dev R_new<-dev^-1 at the same instant. Then
	 * X_BEAC = R(θ) X_old = R(θ + a) X_new (Eq. 1): every particle's θ turns by a, widened by
	 * vio_reset_heading_sigma_deg and by what the phone may have turned between the two
	 * samples, and the magnetometer's last direction in F_AR turns by −a with it. Positions
	 * stay. Only when the samples are more than vio_reset_max_gap_s apart, or an attitude is
	 * missing, is θ unknown again: drawn from the map or uniform (respread_heading).
	 */
	void restart_frame(const VioInput &v, double dt)
	{
		const double qo[4] = {vio.qw, vio.qx, vio.qy, vio.qz};
		const double qn[4] = {v.qw, v.qx, v.qy, v.qz};
		const double no = qo[0] * qo[0] + qo[1] * qo[1] + qo[2] * qo[2] + qo[3] * qo[3];
		const double nn = qn[0] * qn[0] + qn[1] * qn[1] + qn[2] * qn[2] + qn[3] * qn[3];
		if (!(cfg.vio_reset_max_gap_s > 0 && dt >= 0 && dt <= cfg.vio_reset_max_gap_s) ||
		    !(std::fabs(no - 1) < 0.01) || !(std::fabs(nn - 1) < 0.01)) {
			// the magnetometer's direction so far is in the old frame: the map can give
			// θ again from the first window in the new one
			phi_t = -1e300;
			clear_window();
			with([&](auto &p) { respread_heading(p); });
			refresh_stats(true);
			status = PoseStatus::converging;
			return;
		}
		// a = the yaw of R_old<-new: the new frame's x axis, through the device frame, in
		// the old frame (horizontal in both, as both frames are gravity-aligned)
		double xd[3], xo[3];
		const double ex[3] = {1, 0, 0};
		quat_rotate(qn[0], -qn[1], -qn[2], -qn[3], ex, xd); // F_new's x in the device frame
		quat_rotate(qo[0], qo[1], qo[2], qo[3], xd, xo);    // ... in F_old
		const double a = det::atan2(xo[1], xo[0]);
		// the phone's own turn between the two samples, at the rate before them
		const double turn = rot_rate * dt;
		const double sg = det::sqrt(cfg.vio_reset_heading_sigma_deg * kDeg *
						    cfg.vio_reset_heading_sigma_deg * kDeg +
					    turn * turn);
		with([&](auto &p) { carry_heading(p, a, sg); });
		phi_ar = wrap_pi(phi_ar - a);
		double c = 0, sn = 0;
		det::sincos(-a, sn, c);
		const double wc = c * win_c - sn * win_s, ws = sn * win_c + c * win_s;
		win_c = wc, win_s = ws;
		counters.vio_resets_carried++;
		refresh_stats(true);
		update_status();
	}

	template <class P> void carry_heading(P &p, double a, double sg)
	{
		Rng &rng = p.rng();
		for (std::size_t i = 0; i < p.size(); i++) {
			pf::ParticleD q = p.get(i);
			q.theta = wrap_pi(q.theta + a + sg * rng.gauss());
			p.set(i, q);
		}
	}

	void reset_motion()
	{
		pending = pf::Motion{};
	}

	// ---- inputs -------------------------------------------------------------------------

	void on_vio(const VioInput &v)
	{
		counters.vio++;
		if (have_vio && v.t < vio.t) {
			counters.vio_backwards++;
			return;
		}
		if (!have_vio) {
			have_vio = true;
			vio = v;
			t_now = std::fmax(t_now, v.t);
			return;
		}
		const double dx = v.px - vio.px, dy = v.py - vio.py, dz = v.pz - vio.pz;
		const double step = det::sqrt(dx * dx + dy * dy + dz * dz);
		const double dt = v.t - vio.t;
		// attitude rate, for rejecting magnetometer samples taken mid-rotation
		const double dot =
			std::fabs(v.qw * vio.qw + v.qx * vio.qx + v.qy * vio.qy + v.qz * vio.qz);
		const double ang = 2 * det::atan2(det::sqrt(std::fmax(0.0, 1 - dot * dot)), dot);
		const double from_origin = det::sqrt(v.px * v.px + v.py * v.py + v.pz * v.pz);
		const bool restart = step > cfg.vio_jump_m && from_origin < 0.05;
		// (across a restart the two attitudes are in different frames: the rate stays)
		rot_rate = dt > 1e-3 && !restart ? ang / dt : rot_rate;
		if (restart) {
			// The AR session restarted at its origin: a new F_AR.
			counters.vio_resets++;
			smooth_t = -1e300;
			if (initialized) {
				// the old frame's motion since the last range, before it is lost
				with([&](auto &p) { p.predict(pending); });
				restart_frame(v, dt);
			}
			reset_motion();
		} else if (step > cfg.vio_jump_m) {
			// Relocalization or loop-closure jump (paper Fig. 2d): not a motion.
			counters.vio_jumps++;
			pending.extra_theta_sigma =
				det::sqrt(pending.extra_theta_sigma * pending.extra_theta_sigma +
					  (3 * kDeg) * (3 * kDeg));
		} else {
			pending.dx += dx;
			pending.dy += dy;
			// VIO's vertical motion is not followed past the height band's edge: a hand-held
			// phone stays in the band, so a climb that would take the cloud's mean out of it
			// is VIO's drift (ARKit's z on slam3d scott/0 rises 0.9 m in 4 s before its
			// tracking resets). The particles' prior alone lets it through: resampling keeps
			// the lowest of a cloud that VIO lifts as a whole. One comparison per VIO sample.
			double vz = dz;
			if (initialized) {
				const double h = st.mz + pending.dz - cfg.height.floor_z_m;
				if (vz > 0 && h + vz > cfg.height.max_m) {
					vz = std::fmax(0.0, cfg.height.max_m - h);
				} else if (vz < 0 && h + vz < cfg.height.min_m) {
					vz = std::fmin(0.0, cfg.height.min_m - h);
				}
			}
			pending.dz += vz;
			if (v.tracking != Tracking::normal) {
				// limited tracking: heading may wander faster
				const double e = 2 * kDeg * det::sqrt(std::fmax(dt, 0.0));
				pending.extra_theta_sigma = det::sqrt(
					pending.extra_theta_sigma * pending.extra_theta_sigma +
					e * e);
			}
		}
		pending.dt += dt > 0 ? dt : 0;
		// the attitude before this one, for attitude_at (not across a reset or a jump)
		have_prev_q = step <= cfg.vio_jump_m;
		prev_q[0] = vio.qw, prev_q[1] = vio.qx, prev_q[2] = vio.qy, prev_q[3] = vio.qz;
		prev_q_t = vio.t;
		vio = v;
		t_now = std::fmax(t_now, v.t);
		// No ranges for a while (out of coverage): keep the cloud moving.
		if (initialized && pending.dt > 1.0) {
			with([&](auto &p) { p.predict(pending); });
			reset_motion();
			refresh_stats(false);
		}
	}

	void on_range(const RangeInput &r)
	{
		counters.ranges++;
		const int bi = beacon_index(r.beacon);
		if (bi < 0) {
			counters.ranges_unknown_beacon++;
			return;
		}
		const double rc = r.range_m - cfg.range_bias_m;
		if (!(rc > cfg.range_min_m && rc < cfg.range_max_m)) {
			counters.ranges_garbage++;
			return;
		}
		if (r.t + 1.0 < t_now) {
			counters.ranges_backwards++;
			return;
		}
		t_now = std::fmax(t_now, r.t);
		const BeaconPos &b = beacons[static_cast<std::size_t>(bi)];
		if (!initialized) {
			with([&](auto &p) { init_from_range(p, b, rc); });
			smooth_t = -1e300;
			if (status == PoseStatus::lost) {
				counters.reinits++;
			}
			initialized = true;
			ever_initialized = true;
			heading_redrawn = false;
			status = PoseStatus::converging;
			misses = 0;
			w_fast = w_slow = -1;
			reset_motion();
			refresh_stats(true);
			range_seq = r.seq;
			return;
		}
		// Outlier gate, only once tracking (a wide cloud has no meaningful prediction).
		if (status == PoseStatus::tracking) {
			double x, y, z;
			mean_now(x, y, z);
			const double d = det::sqrt((x - b.x) * (x - b.x) + (y - b.y) * (y - b.y) +
						   (z - b.z) * (z - b.z));
			const double nu = rc - d;
			const double sc = det::sqrt(cfg.range.sigma_m * cfg.range.sigma_m +
						    sigma_xy * sigma_xy + sigma_z * sigma_z);
			const double g = std::fmax(cfg.gate_min_m, cfg.gate_sigmas * sc);
			int &gb = gate_beacon[static_cast<std::size_t>(bi)];
			if (nu < -g ||
			    nu > g + cfg.range.nlos_mean_m + 3 * cfg.range.nlos_sigma_m) {
				gb++;
				gate_global++;
				if (gb < cfg.gate_reopen && gate_global < 2 * cfg.gate_reopen) {
					counters.ranges_gated++;
					return;
				}
				counters.gate_reopens++;
			}
			gb = 0;
			gate_global = 0;
		}
		std::size_t cls = 0;
		if (cfg.use_nlos_hint && r.nlos >= 0) {
			cls = r.nlos < 0.25 ? 0 : (r.nlos < 0.5 ? 1 : (r.nlos < 0.75 ? 2 : 3));
		}
		const double bp[3] = {b.x, b.y, b.z};
		// The height prior every height_every-th update: a constraint, not a measurement.
		const bool height =
			counters.ranges_applied % static_cast<std::uint64_t>(cfg.height_every) == 0;
		const double lik = with(
			[&](auto &p) { return p.predict_update(pending, bp, rc, cls, height); });
		reset_motion();
		counters.ranges_applied++;
		counters.range_log_likelihood += det::log(lik > 1e-300 ? lik : 1e-300);
		range_seq = r.seq;
		misses = ((misses << 1) | (lik < cfg.lost_likelihood ? 1u : 0u)) & 0xFFFFu;
		inject(lik);
		const bool resample = with([&](auto &p) {
			if (p.ess_fraction() < cfg.ess_threshold ||
			    (cfg.resample_every > 0 && ++since_resample >= cfg.resample_every)) {
				since_resample = 0;
				p.resample(cfg.regularization);
				return true;
			}
			if (p.pending_diffusion().dt > cfg.diffuse_interval_s) {
				p.diffuse(); // process noise at least once a second
			}
			return false;
		});
		if (resample) {
			counters.resamples++;
		}
		// A resample refreshed the spread; without one, refresh it every 8 updates.
		refresh_stats(!resample && ++since_full >= 8);
		if (resample) {
			since_full = 0;
		}
		if (popcount16(misses) >= cfg.lost_misses) {
			// The fit collapsed: start over from the next range.
			status = PoseStatus::lost;
			initialized = false;
			misses = 0;
			return;
		}
		redraw_headings_once_placed();
		update_status();
		if (status == PoseStatus::tracking) {
			counters.ranges_tracking++;
			const double h = st.mz - cfg.height.floor_z_m;
			counters.ranges_height_top +=
				h > cfg.height.max_m - EstimatorCounters::kHeightEdgeM ? 1 : 0;
			counters.ranges_height_bottom +=
				h < cfg.height.min_m + EstimatorCounters::kHeightEdgeM ? 1 : 0;
		}
	}

	// Eq. 4 again once the ranges have placed the phone. The first range put the particles on
	// a shell metres wide, each with a heading from the map where it stood, and the ranges
	// since kept the few near the phone: their headings were read from the map at the wrong
	// spots, and resampling has left only a few dozen distinct ones. So when the cloud is
	// first narrower than map_redraw_sigma_xy, still converging, every particle draws its
	// heading anew where it now is (as a heading injection does; uniform off the map).
	// cic/0 from the other half's map, seeds 1-8: 79.7% of starts within 10° at 2 s without
	// this, 83.5% with it (daemon/core/README.md).
	void redraw_headings_once_placed()
	{
		if (heading_redrawn || status != PoseStatus::converging ||
		    !(sigma_xy < cfg.map_redraw_sigma_xy) || map == nullptr || !recent_phi()) {
			return;
		}
		// Where the map does not answer at the cloud's mean, or answers less surely than the
		// cloud already knows its heading, a redraw would throw away what the ranges and the
		// motion have taught the cloud: wait, still converging, for a spot where it does.
		double mx, my, mz;
		mean_now(mx, my, mz);
		const MagLookup l = map->lookup(mx, my, cfg.map_min_confidence);
		if (!l.ok || l.confidence < cfg.map_min_confidence ||
		    !(l.sigma_rad < sigma_theta)) {
			return;
		}
		heading_redrawn = true;
		with([&](auto &p) {
			Rng &rng = p.rng();
			return p.redraw_headings(
				1.0, [&](double x, double y) { return draw_heading(rng, x, y); });
		});
		counters.heading_redraws++;
		refresh_stats(true);
	}

	// The device attitude at a magnetometer sample's time (attitude_at), into mq.
	void mag_q(double t)
	{
		const double q1[4] = {vio.qw, vio.qx, vio.qy, vio.qz};
		if (have_prev_q && cfg.mag_attitude_interpolate) {
			attitude_at(prev_q, prev_q_t, q1, vio.t, t, 3.0, mq);
		} else {
			mq[0] = q1[0], mq[1] = q1[1], mq[2] = q1[2], mq[3] = q1[3];
		}
	}

	// The platform's calibration state this session's samples were calibrated under (once
	// known), and which of the map's device calibrations belongs to it (decided once, with
	// the first map that has calibrations).
	void calibration(const MagInput &m)
	{
		if (!cal_known) {
			if (!m.has_platform_bias) {
				return;
			}
			for (int k = 0; k < 3; k++) {
				cal_pb[k][cal_n] = m.platform_bias[k];
			}
			if (++cal_n < kCalSamples) {
				return;
			}
			// the median: calibrated and uncalibrated rows are not always the same instant
			for (int k = 0; k < 3; k++) {
				std::sort(cal_pb[k], cal_pb[k] + kCalSamples);
				cal_med[k] = cal_pb[k][kCalSamples / 2];
			}
			cal_known = true;
		}
		if (cal_decided || !map || !cfg.mag_map_calibration ||
		    map->calibrations().empty()) {
			return;
		}
		cal_decided = true;
		if (const auto *c = map->find_calibration(cal_med, cfg.mag_calibration_match_ut,
							  cfg.mag_device)) {
			for (int k = 0; k < 3; k++) {
				cal_b[k] = c->hard_iron[k];
			}
			cal_applied = true;
		} else if (cfg.mag_calibration_fallback) {
			const std::size_t n = map->mean_calibration(cfg.mag_device, cal_b);
			cal_applied = cal_fallback = n > 0;
			counters.mag_calibration_fallback_of = n;
		}
	}

	void on_mag(const MagInput &m)
	{
		counters.mag++;
		calibration(m);
		const double *hi = cfg.mag_hard_iron_ut;
		const double bd[3] = {m.bx - hi[0] - cal_b[0], m.by - hi[1] - cal_b[1],
				      m.bz - hi[2] - cal_b[2]};
		counters.mag_map_calibrated += cal_applied ? 1 : 0;
		counters.mag_map_calibrated_fallback += cal_fallback ? 1 : 0;
		const double norm = det::sqrt(bd[0] * bd[0] + bd[1] * bd[1] + bd[2] * bd[2]);
		if (!have_vio || !m.calibrated || norm < 1.0 ||
		    rot_rate > cfg.mag_max_rotation_rad_s) {
			counters.mag_rejected++;
			return;
		}
		double ba[3];
		mag_q(m.t + cfg.mag_time_offset_s);
		quat_rotate(mq[0], mq[1], mq[2], mq[3], bd, ba); // paper §IV Step 2
		const double h = det::sqrt(ba[0] * ba[0] + ba[1] * ba[1]);
		if (h < 2.0) {
			counters.mag_rejected++;
			return;
		}
		const double phi = det::atan2(ba[1], ba[0]); // Step 3: horizontal direction in F_AR
		const double inc = det::atan2(-ba[2], h);
		t_now = std::fmax(t_now, m.t);
		if (win_t0 < 0) {
			win_t0 = m.t;
		}
		win_c += ba[0] / h;
		win_s += ba[1] / h;
		win_mag += norm;
		win_h += h;
		win_inc += inc;
		win_n++;
		contribute(m.t, phi, norm, inc, bd);
		if (m.t - win_t0 >= cfg.mag_period_s) {
			close_window();
		}
	}

	// θ for map contributions: an exponential average of the converged estimates (unit
	// vectors, so it is a circular mean), restarted after a gap or a jump and whenever the
	// session's F_AR or fix starts over (smooth_t = -inf).
	double smoothed_theta(double t)
	{
		const double th = theta_mean();
		const double tau = cfg.contribute_theta_smooth_s;
		const double dt = t - smooth_t;
		double c = 0, s = 0;
		det::sincos(th, s, c);
		const double prev = det::atan2(smooth_s, smooth_c);
		if (!(tau > 0) || !(dt >= 0) || dt > cfg.contribute_theta_gap_s ||
		    std::fabs(wrap_pi(th - prev)) > cfg.contribute_theta_jump_deg * kDeg) {
			smooth_c = c;
			smooth_s = s;
		} else {
			const double a = dt / (tau + dt);
			smooth_c += a * (c - smooth_c);
			smooth_s += a * (s - smooth_s);
		}
		smooth_t = t;
		return det::atan2(smooth_s, smooth_c);
	}

	// Step 4: map observations from converged sessions.
	void contribute(double t, double phi, double norm, double inc, const double bd[3])
	{
		if (!initialized || status != PoseStatus::tracking ||
		    sigma_theta > cfg.contribute_sigma_theta_deg * kDeg ||
		    sigma_xy > cfg.contribute_sigma_xy) {
			return;
		}
		double x, y, z;
		mean_now(x, y, z);
		const double th = smoothed_theta(t);
		// device pointing direction: its y axis (top edge) projected on the horizontal
		const double yd[3] = {0, 1, 0};
		double ya[3];
		quat_rotate(mq[0], mq[1], mq[2], mq[3], yd, ya);
		MagObservation o;
		o.x = x;
		o.y = y;
		o.dir_rad = wrap_pi(phi + th);
		o.magnitude_ut = norm;
		o.inclination_rad = inc;
		o.device_yaw_rad = wrap_pi(det::atan2(ya[1], ya[0]) + th);
		o.session = session_tag;
		for (int k = 0; k < 3; k++) {
			o.dev[k] = bd[k];
		}
		for (int k = 0; k < 4; k++) {
			o.q[k] = mq[k];
		}
		o.theta = th;
		contributions.push_back(o);
	}

	void clear_window()
	{
		win_c = win_s = win_mag = win_inc = win_h = 0;
		win_n = 0;
		win_t0 = -1;
	}

	void close_window()
	{
		const double n = win_n;
		const double R = det::sqrt(win_c * win_c + win_s * win_s) / n;
		const double phi = det::atan2(win_s, win_c);
		const double h = win_h / n;
		clear_window();
		if (R < 0.9) {
			counters.mag_windows_disturbed++;
			return; // the field direction moved within the window: disturbed, skip
		}
		phi_ar = phi;
		phi_t = t_now;
		h_ar = h;
		if (!initialized || !map) {
			return;
		}
		heading_update();
	}

	// The map as a heading measurement throughout tracking: θ = M_BEAC(x, y) − M_AR (Eq. 4),
	// once per new cell (map errors are spatially correlated: repeating a measurement at the
	// same spot is not new information).
	void heading_update()
	{
		double x, y, z;
		mean_now(x, y, z);
		const double moved = det::sqrt((x - last_heading_x) * (x - last_heading_x) +
					       (y - last_heading_y) * (y - last_heading_y));
		// A measurement at the spot of the previous one shares its map error: repeat it, but
		// with σ grown by sqrt(1 + repeats), so k of them weigh like one (their job is to
		// wash out the uniform floor, not to add confidence).
		if (moved < cfg.mag_move_m) {
			heading_repeats++;
		} else {
			heading_repeats = 0;
		}
		const double inflate = det::sqrt(1.0 + heading_repeats);
		const double ms = mag_sigma();
		double lik = 1;
		if (sigma_xy > cfg.mag_each_sigma_xy) {
			// Wide cloud: the map is read where each particle is.
			const MagMap *mp = map;
			const double phi = phi_ar, minc = cfg.map_min_confidence;
			lik = with([&](auto &p) {
				return p.update_heading_each(
					[&](double px, double py, double &th, double &sg) {
						const MagLookup l = mp->lookup(px, py, minc);
						if (!l.ok || l.confidence < minc) {
							return false;
						}
						th = l.mean_rad - phi;
						sg = inflate *
						     det::sqrt(l.sigma_rad * l.sigma_rad + ms * ms);
						return true;
					});
			});
		} else {
			const MagLookup l = map->lookup(x, y, cfg.map_min_confidence);
			if (!l.ok || l.confidence < cfg.map_min_confidence) {
				counters.heading_no_map++;
				return;
			}
			// the map's own variation over where the phone may be: a field that turns
			// fast near it makes one lookup at the mean a weaker measurement
			const double sp = map->spread(x, y, cfg.map_position_spread * sigma_xy,
						      cfg.map_min_confidence, l.mean_rad);
			const double sg =
				inflate * det::sqrt(l.sigma_rad * l.sigma_rad + ms * ms + sp * sp);
			lik = with(
				[&](auto &p) { return p.update_heading(l.mean_rad - phi_ar, sg); });
		}
		(void)lik;
		counters.heading_updates++;
		if (heading_repeats == 0) {
			last_heading_x = x;
			last_heading_y = y;
		}
		last_heading_t = t_now;
		const bool resample = with([&](auto &p) {
			if (p.ess_fraction() < cfg.ess_threshold) {
				p.resample(cfg.regularization);
				return true;
			}
			return false;
		});
		counters.resamples += resample;
		refresh_stats(true);
		update_status();
	}

	PoseOutput pose() const
	{
		PoseOutput o;
		o.t = t_now;
		o.status = status;
		o.range_seq = range_seq;
		if (!ever_initialized) {
			return o;
		}
		mean_now(o.x, o.y, o.z);
		o.theta = theta_mean();
		o.scale = st.s_mean;
		o.sigma_xy = sigma_xy;
		o.sigma_z = sigma_z;
		o.sigma_theta = sigma_theta;
		// Eq. 1: X_BEAC = R(θ) X_AR + T
		const double s = theta_sin, c = theta_cos;
		o.tx = o.x - (c * vio.px - s * vio.py);
		o.ty = o.y - (s * vio.px + c * vio.py);
		o.tz = o.z - vio.pz;
		return o;
	}
};

Estimator::Estimator(const EstimatorConfig &cfg, const std::vector<BeaconPos> &beacons,
		     const MagMap *map)
    : impl_(std::make_unique<Impl>(cfg, beacons, map))
{
}
Estimator::~Estimator() = default;
Estimator::Estimator(Estimator &&) noexcept = default;
Estimator &Estimator::operator=(Estimator &&) noexcept = default;

void Estimator::on_vio(const VioInput &v) noexcept
{
	impl_->on_vio(v);
}
void Estimator::on_mag(const MagInput &m) noexcept
{
	impl_->on_mag(m);
}
void Estimator::on_range(const RangeInput &r) noexcept
{
	impl_->on_range(r);
}
void Estimator::set_map(const MagMap *map) noexcept
{
	impl_->map = map;
}
PoseOutput Estimator::pose() const noexcept
{
	return impl_->pose();
}
PoseStatus Estimator::status() const noexcept
{
	return impl_->status;
}
const EstimatorCounters &Estimator::counters() const noexcept
{
	return impl_->counters;
}

bool Estimator::platform_bias(double pb[3]) const noexcept
{
	for (int k = 0; k < 3; k++) {
		pb[k] = impl_->cal_med[k];
	}
	return impl_->cal_known;
}

void Estimator::applied_calibration(double b[3]) const noexcept
{
	for (int k = 0; k < 3; k++) {
		b[k] = impl_->cal_b[k];
	}
}

std::vector<MagObservation> Estimator::take_contributions()
{
	return std::exchange(impl_->contributions, {});
}

std::size_t Estimator::bytes_per_particle() const noexcept
{
	return impl_->fixed ? pf::ParticleFilter<pf::FixedTraits>::bytes_per_particle()
			    : pf::ParticleFilter<pf::DoubleTraits>::bytes_per_particle();
}

std::string input_summary(const EstimatorCounters &c)
{
	const auto u = [](std::uint64_t v) { return static_cast<unsigned long long>(v); };
	char b[512];
	std::snprintf(b, sizeof(b),
		      "ranges %llu (applied %llu, gated %llu, garbage %llu, unknown beacon %llu, "
		      "out of order %llu); VIO %llu (jumps %llu, AR restarts %llu with the heading "
		      "carried over %llu, out of order %llu); magnetometer %llu (rejected %llu, "
		      "disturbed windows %llu); resamplings %llu, re-initializations %llu, gate "
		      "reopenings %llu",
		      u(c.ranges), u(c.ranges_applied), u(c.ranges_gated), u(c.ranges_garbage),
		      u(c.ranges_unknown_beacon), u(c.ranges_backwards), u(c.vio), u(c.vio_jumps),
		      u(c.vio_resets), u(c.vio_resets_carried), u(c.vio_backwards), u(c.mag),
		      u(c.mag_rejected), u(c.mag_windows_disturbed), u(c.resamples), u(c.reinits),
		      u(c.gate_reopens));
	return b;
}

std::string height_edge_note(const EstimatorCounters &c, const pf::HeightModel &h)
{
	if (c.ranges_tracking < 100) {
		return {};
	}
	const double n = static_cast<double>(c.ranges_tracking);
	const double top = static_cast<double>(c.ranges_height_top) / n,
		     bottom = static_cast<double>(c.ranges_height_bottom) / n;
	if (!(top > 0.5 || bottom > 0.5)) {
		return {};
	}
	// at the top the ranges read short (too much subtracted), at the bottom long
	const bool at_top = top > 0.5;
	char b[400];
	std::snprintf(b, sizeof(b),
		      "the ranges held the phone within %.1f m of the height band's %s (%.2f m) "
		      "after %.0f%% of its tracked ranges: the ranges read %s, so range_bias_m (a "
		      "site's uwb bias_m) may be too %s (test/eval/range_bias_profile.py), or the "
		      "phone is carried %s height_%s_m",
		      EstimatorCounters::kHeightEdgeM, at_top ? "top" : "bottom",
		      at_top ? h.max_m : h.min_m, 100 * (at_top ? top : bottom),
		      at_top ? "short" : "long", at_top ? "large" : "small",
		      at_top ? "above" : "below", at_top ? "max" : "min");
	return b;
}

} // namespace lodestone
