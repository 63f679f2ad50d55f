// SPDX-License-Identifier: BSD-3-Clause
//
// The particle filter of paper §IV over the state (x, y, z, θ, s): position in F_BEAC, the yaw
// θ_AR→BEAC, and the VIO scale s. One implementation, templated on its arithmetic (Sophus
// style): FixedTraits is production — integer positions, binary-angle θ, integer weights whose
// sums are exact, tables instead of libm, no per-particle divide — and DoubleTraits is the
// reference that evaluates the model equations (models.hpp) directly. Both consume the same
// random stream, so on the same seed they differ only by arithmetic.
//
// Pure core: no I/O, no clock, no allocation after construction; every input carries its own
// time. noexcept throughout.
//
// Cost model (the production path): each range update is one fused pass over the particles —
// motion since the last update, the range likelihood, the height prior, the weight update and
// the weighted sums for the estimate — plus an O(N) systematic resampling when the effective
// sample size falls below a threshold, done in place.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <type_traits>
#include <vector>

#include "core/ensure.hpp"
#include "core/fixed.hpp"
#include "core/models.hpp"
#include "core/rng.hpp"

namespace lodestone::pf {

/// Motion since the previous update, from VIO (paper §III): a displacement in F_AR.
struct Motion {
	double dx = 0, dy = 0, dz = 0; ///< [m] in F_AR, z up
	double dt = 0;                 ///< [s]
	double extra_theta_sigma = 0;  ///< [rad] added heading diffusion (unreliable VIO)
};

/// Tunables of the per-particle models (the filter's Config holds these and more).
struct ProcessModel {
	double distance_sigma = 0.03;      ///< per-step distance noise, fraction of δd (§III)
	double heading_sigma_rad = 0.0087; ///< σθ: heading drift [rad/√s] (§III: N(0, δt σθ²))
	double scale_min = 0.80, scale_max = 1.25;
};

/// A particle as doubles (tests, initialization, output).
struct ParticleD {
	double x, y, z, theta, s;
};

/// Weighted statistics of the cloud.
struct CloudStats {
	double w_sum = 0;       ///< sum of weights (the traits' own units)
	double ess = 0;         ///< effective sample size (Σw)² / Σw²
	double mx = 0, my = 0, mz = 0;
	double vx = 0, vy = 0, vz = 0;  ///< variances [m²] (full pass only)
	double cos_mean = 0, sin_mean = 0; ///< E[cos θ], E[sin θ]
	double s_mean = 1, s_var = 0;      ///< (full pass only)
};

// ---------------------------------------------------------------------------------------------
// Arithmetic: fixed point (production)

struct FixedTraits {
	static constexpr const char *name = "fixed";
	using pos_t = fx::q16_16;
	using ang_t = fx::bam16;
	using scl_t = fx::uq1_15;
	using wt_t = std::uint32_t;

	static pos_t pos(double m) { return fx::to_q16(m); }
	static double pos_m(pos_t p) { return fx::from_q16(p); }
	static ang_t ang(double rad) { return fx::to_bam(rad); }
	static double ang_rad(ang_t a) { return fx::from_bam(a); }
	static scl_t scl(double s) { return static_cast<scl_t>(fx::round_to_i64(s * fx::kScaleOne)); }
	static double scl_d(scl_t s) { return static_cast<double>(s) / fx::kScaleOne; }

	struct MotionStep {
		std::int32_t dx, dy, dz;  // Q16.16
		std::int32_t th_sigma;    // binary-angle units per σ
		std::int32_t dist_sigma;  // Q12 fraction
		bool moving;
	};
	static MotionStep motion_step(const Motion &m, const ProcessModel &pm)
	{
		const double th = std::sqrt(m.dt > 0 ? m.dt : 0) * pm.heading_sigma_rad;
		const double ths = std::sqrt(th * th + m.extra_theta_sigma * m.extra_theta_sigma);
		MotionStep s{pos(m.dx), pos(m.dy), pos(m.dz),
			     static_cast<std::int32_t>(fx::round_to_i64(ths * fx::kBamPerRad)),
			     static_cast<std::int32_t>(fx::round_to_i64(pm.distance_sigma * 4096)),
			     false};
		s.moving = s.dx != 0 || s.dy != 0 || s.dz != 0;
		return s;
	}

	/// Paper §III motion: rotate the VIO delta by the particle's θ, scale it by its s and a
	/// per-step distance noise N(1, σ_d²), and let θ drift by N(0, δt σθ²). @p r: 32 random bits.
	static void move(pos_t &x, pos_t &y, pos_t &z, ang_t &th, scl_t s, std::uint32_t r,
			 const MotionStep &m)
	{
		const std::int32_t g1 = Rng::gauss_q12(r);
		const std::int32_t g2 = Rng::gauss_q12(r << fx::kGaussBits);
		th = static_cast<ang_t>(th + ((g2 * m.th_sigma + 2048) >> 12));
		if (!m.moving) {
			return;
		}
		const std::int64_t c = fx::cos_q14(th), sn = fx::sin_q14(th);
		const std::int64_t bx = (c * m.dx - sn * m.dy + (1 << 13)) >> 14; // Q16.16
		const std::int64_t by = (sn * m.dx + c * m.dy + (1 << 13)) >> 14;
		const std::int64_t k = (static_cast<std::int64_t>(s) * (4096 + ((g1 * m.dist_sigma) >> 12))) >> 12; // Q15
		x += static_cast<pos_t>((bx * k + (1 << 14)) >> 15);
		y += static_cast<pos_t>((by * k + (1 << 14)) >> 15);
		z += static_cast<pos_t>((static_cast<std::int64_t>(m.dz) * k + (1 << 14)) >> 15);
	}

	// Likelihood tables: Q0.16 factors (65,535 = 1) over a grid of the argument.
	static constexpr int kRangeStepShift = 8;   // 1/256 m per entry
	static constexpr double kRangeMin = -1.5;   // [m]
	static constexpr double kRangeMax = 4.5;
	static constexpr int kRangeEntries = static_cast<int>((kRangeMax - kRangeMin) * 256);
	static constexpr int kHeightStepShift = 9;  // 1/128 m per entry
	static constexpr double kHeightBelow = 1.5; // table spans floor - 1.5 m .. floor + 4.5 m
	static constexpr int kHeightEntries = 6 * 128;

	struct RangeTable {
		std::vector<std::uint16_t> lik; // kRangeEntries
		std::uint16_t outside;          // beyond the table: the floor
	};
	static RangeTable range_table(const RangeModel &rm)
	{
		RangeTable t{std::vector<std::uint16_t>(kRangeEntries), 0};
		const double peak = rm.peak();
		for (int i = 0; i < kRangeEntries; i++) {
			const double e = kRangeMin + (i + 0.5) / 256.0;
			t.lik[static_cast<std::size_t>(i)] = q16(rm.density(e) / peak);
		}
		t.outside = q16(rm.density(1e3) / peak);
		return t;
	}
	struct HeightTable {
		std::vector<std::uint16_t> f;
		pos_t z0; // table origin
	};
	static HeightTable height_table(const HeightModel &hm)
	{
		HeightTable t{std::vector<std::uint16_t>(kHeightEntries), pos(hm.floor_z_m - kHeightBelow)};
		for (int i = 0; i < kHeightEntries; i++) {
			const double z = hm.floor_z_m - kHeightBelow + (i + 0.5) / 128.0;
			t.f[static_cast<std::size_t>(i)] = q16(hm.factor(z));
		}
		return t;
	}

	struct RangeStep {
		pos_t bx, by, bz, r, emin;
		const RangeTable *tab;
	};
	static RangeStep range_step(double bx, double by, double bz, double r, const RangeTable &t)
	{
		return {pos(bx), pos(by), pos(bz), pos(r), pos(kRangeMin), &t};
	}

	/// Range likelihood factor, Q0.16.
	static std::uint32_t range_factor(pos_t x, pos_t y, pos_t z, const RangeStep &rs)
	{
		const std::int64_t ex = x - rs.bx, ey = y - rs.by, ez = z - rs.bz;
		const std::uint64_t d2 = static_cast<std::uint64_t>(ex * ex + ey * ey + ez * ez);
		const pos_t d = static_cast<pos_t>(fx::isqrt64(d2)); // Q32.32 -> Q16.16
		const std::uint32_t idx =
			static_cast<std::uint32_t>(rs.r - d - rs.emin) >> kRangeStepShift;
		return idx < static_cast<std::uint32_t>(kRangeEntries) ? rs.tab->lik[idx] : rs.tab->outside;
	}

	static std::uint32_t height_factor(pos_t z, const HeightTable &t)
	{
		std::int64_t idx = (static_cast<std::int64_t>(z) - t.z0) >> kHeightStepShift;
		idx = idx < 0 ? 0 : (idx >= kHeightEntries ? kHeightEntries - 1 : idx);
		return t.f[static_cast<std::size_t>(idx)];
	}

	/// Heading table: wrapped Gaussian over the circle, 1,024 entries (0.35°).
	static constexpr int kHeadingBits = 10;
	using HeadingTable = std::vector<std::uint16_t>;
	static HeadingTable heading_table(const HeadingModel &hm, double sigma_rad)
	{
		HeadingTable t(1u << kHeadingBits);
		for (std::size_t i = 0; i < t.size(); i++) {
			double d = (static_cast<double>(i) + 0.5) / static_cast<double>(t.size()) *
					   2 * fx::det::kPi -
				   fx::det::kPi;
			t[i] = q16(hm.factor(d, sigma_rad));
		}
		return t;
	}
	static std::uint32_t heading_factor(ang_t th, ang_t meas, const HeadingTable &t)
	{
		const std::uint16_t d = static_cast<std::uint16_t>(th - meas + 0x8000u);
		return t[d >> (16 - kHeadingBits)];
	}

	static std::uint16_t q16(double f)
	{
		const std::int64_t v = fx::round_to_i64(f * 65535.0);
		return static_cast<std::uint16_t>(v < 1 ? 1 : (v > 65535 ? 65535 : v));
	}
};

// ---------------------------------------------------------------------------------------------
// Arithmetic: double (reference)

struct DoubleTraits {
	static constexpr const char *name = "double";
	using pos_t = double;
	using ang_t = double;
	using scl_t = double;
	using wt_t = double;

	static pos_t pos(double m) { return m; }
	static double pos_m(pos_t p) { return p; }
	static ang_t ang(double rad) { return wrap(rad); }
	static double ang_rad(ang_t a) { return a; }
	static scl_t scl(double s) { return s; }
	static double scl_d(scl_t s) { return s; }

	static double wrap(double a)
	{
		a = std::remainder(a, 2 * M_PI);
		return a;
	}

	struct MotionStep {
		double dx, dy, dz, th_sigma, dist_sigma;
		bool moving;
	};
	static MotionStep motion_step(const Motion &m, const ProcessModel &pm)
	{
		const double th = std::sqrt(m.dt > 0 ? m.dt : 0) * pm.heading_sigma_rad;
		return {m.dx, m.dy, m.dz,
			std::sqrt(th * th + m.extra_theta_sigma * m.extra_theta_sigma),
			pm.distance_sigma, m.dx != 0 || m.dy != 0 || m.dz != 0};
	}
	static void move(pos_t &x, pos_t &y, pos_t &z, ang_t &th, scl_t s, std::uint32_t r,
			 const MotionStep &m)
	{
		const double g1 = static_cast<double>(Rng::gauss_q12(r)) / fx::kGaussOne;
		const double g2 = static_cast<double>(Rng::gauss_q12(r << fx::kGaussBits)) / fx::kGaussOne;
		th = wrap(th + g2 * m.th_sigma);
		if (!m.moving) {
			return;
		}
		const double c = std::cos(th), sn = std::sin(th);
		const double k = s * (1.0 + g1 * m.dist_sigma);
		x += k * (c * m.dx - sn * m.dy);
		y += k * (sn * m.dx + c * m.dy);
		z += k * m.dz;
	}

	struct RangeTable {
		RangeModel model;
		double peak;
	};
	static RangeTable range_table(const RangeModel &rm) { return {rm, rm.peak()}; }
	struct HeightTable {
		HeightModel model;
	};
	static HeightTable height_table(const HeightModel &hm) { return {hm}; }

	struct RangeStep {
		double bx, by, bz, r;
		const RangeTable *tab;
	};
	static RangeStep range_step(double bx, double by, double bz, double r, const RangeTable &t)
	{
		return {bx, by, bz, r, &t};
	}
	static double range_factor(pos_t x, pos_t y, pos_t z, const RangeStep &rs)
	{
		const double ex = x - rs.bx, ey = y - rs.by, ez = z - rs.bz;
		const double e = rs.r - std::sqrt(ex * ex + ey * ey + ez * ez);
		return rs.tab->model.density(e) / rs.tab->peak;
	}
	static double height_factor(pos_t z, const HeightTable &t) { return t.model.factor(z); }

	struct HeadingTable {
		HeadingModel model;
		double sigma;
	};
	static HeadingTable heading_table(const HeadingModel &hm, double sigma_rad)
	{
		return {hm, sigma_rad};
	}
	static double heading_factor(ang_t th, ang_t meas, const HeadingTable &t)
	{
		return t.model.factor(wrap(th - meas), t.sigma);
	}
};

// ---------------------------------------------------------------------------------------------

/// σ levels of the prebuilt heading tables [deg]; a heading update uses the nearest level in
/// both arithmetics, so fixed and double see the same model.
inline constexpr double kHeadingSigmaLevelsDeg[] = {2, 3, 4.5, 6.5, 9, 13, 18, 25, 35, 50, 70};
inline constexpr std::size_t kHeadingLevels = sizeof(kHeadingSigmaLevelsDeg) / sizeof(double);

/// Index of the level nearest to @p sigma_rad (geometric distance).
inline std::size_t heading_level(double sigma_rad) noexcept
{
	const double deg = sigma_rad * 57.295779513082320876798154814105;
	std::size_t best = 0;
	for (std::size_t i = 1; i < kHeadingLevels; i++) {
		const double mid = fx::det::sqrt(kHeadingSigmaLevelsDeg[i - 1] * kHeadingSigmaLevelsDeg[i]);
		if (deg > mid) {
			best = i;
		}
	}
	return best;
}

inline double heading_level_rad(std::size_t level) noexcept
{
	return kHeadingSigmaLevelsDeg[level] / 57.295779513082320876798154814105;
}

/**
 * The particle cloud and its four operations (paper §IV: initialization, motion update,
 * measurement update, resampling). Storage is structure-of-arrays, allocated once.
 *
 * Weights: in FixedTraits an unsigned 32-bit integer per particle whose exact integer total
 * stays below 2^32; normalization is a power-of-two shift folded into the next update (no
 * divide per particle). In DoubleTraits a double, normalized by one reciprocal per update.
 */
template <class T> class ParticleFilter {
public:
	using pos_t = typename T::pos_t;
	using ang_t = typename T::ang_t;
	using scl_t = typename T::scl_t;
	using wt_t = typename T::wt_t;
	static constexpr bool kFixed = std::is_integral_v<wt_t>;

	/**
	 * @param n       number of particles. Precondition: 0 < n <= 2^17.
	 * @param seed    random stream
	 * @param ranges  one range model per NLOS class (predict_update's @c table). Precondition:
	 *                not empty.
	 */
	ParticleFilter(std::size_t n, std::uint64_t seed, const ProcessModel &pm,
		       const std::vector<RangeModel> &ranges, const HeightModel &hm,
		       const HeadingModel &headm)
		: n_(n), rng_(seed), pm_(pm), hm_(hm), x_(n), y_(n), z_(n), th_(n), s_(n), w_(n),
		  height_tab_(T::height_table(hm))
	{
		LS_ENSURE(n > 0 && n <= (1u << 17), "particle count out of range");
		LS_ENSURE(!ranges.empty(), "at least one range model");
		for (const auto &m : ranges) {
			range_tab_.push_back(T::range_table(m));
		}
		for (std::size_t l = 0; l < kHeadingLevels; l++) {
			heading_tab_.push_back(T::heading_table(headm, heading_level_rad(l)));
		}
		reset_weights();
	}

	std::size_t size() const noexcept { return n_; }
	std::size_t range_classes() const noexcept { return range_tab_.size(); }
	Rng &rng() noexcept { return rng_; }
	const ProcessModel &process_model() const noexcept { return pm_; }
	const HeightModel &height_model() const noexcept { return hm_; }

	/// Bytes of state per particle (all this class allocates per particle).
	static constexpr std::size_t bytes_per_particle()
	{
		return 3 * sizeof(pos_t) + sizeof(ang_t) + sizeof(scl_t) + sizeof(wt_t);
	}

	/// Set particle @p i (initialization). Call reset_weights() after a batch.
	void set(std::size_t i, const ParticleD &p) noexcept
	{
		x_[i] = T::pos(p.x);
		y_[i] = T::pos(p.y);
		z_[i] = T::pos(p.z);
		th_[i] = T::ang(p.theta);
		s_[i] = T::scl(clamp_scale(p.s));
		stats_valid_ = false;
	}
	ParticleD get(std::size_t i) const noexcept
	{
		return {T::pos_m(x_[i]), T::pos_m(y_[i]), T::pos_m(z_[i]), T::ang_rad(th_[i]),
			T::scl_d(s_[i])};
	}
	/// Normalized weight of particle @p i (the weights sum to 1).
	double weight(std::size_t i) const noexcept
	{
		return static_cast<double>(w_[i]) / static_cast<double>(total());
	}
	/// Raw weight (tests: exactness of sums).
	wt_t raw_weight(std::size_t i) const noexcept { return w_[i]; }
	/// Exact total of the raw weights (an integer for FixedTraits).
	auto total() const noexcept
	{
		if constexpr (kFixed) {
			std::uint64_t t = 0;
			for (auto w : w_) {
				t += w;
			}
			return t;
		} else {
			double t = 0;
			for (auto w : w_) {
				t += w;
			}
			return t;
		}
	}

	/// Uniform weights: ⌊(2^32 − 1)/N⌋ each (fixed) or 1/N (double).
	void reset_weights() noexcept
	{
		if constexpr (kFixed) {
			const wt_t u = static_cast<wt_t>(0xFFFFFFFFu / n_);
			for (auto &w : w_) {
				w = u;
			}
			prev_total_ = static_cast<std::uint64_t>(u) * n_;
			shift_ = 0;
		} else {
			for (auto &w : w_) {
				w = 1.0 / static_cast<double>(n_);
			}
			norm_ = 1.0;
		}
		stats_valid_ = false;
	}

	/**
	 * Motion update followed by a range measurement update, in one pass (the hot path).
	 * @param m          VIO motion since the previous update
	 * @param beacon     beacon position in F_BEAC [m]
	 * @param range_m    measured range, bias-corrected [m]
	 * @param table      range-likelihood class (NLOS level). Precondition: < range_classes().
	 * @param use_height apply the height prior in this update
	 * @return the marginal likelihood of the measurement under the cloud, Σ w L H / Σ w,
	 *         in [0, 1]: near 1 when every particle agrees with it, near the floor of the
	 *         likelihood when none does (lost detection)
	 */
	double predict_update(const Motion &m, const double beacon[3], double range_m,
			      std::size_t table, bool use_height) noexcept
	{
		const auto ms = T::motion_step(m, pm_);
		const auto rs = T::range_step(beacon[0], beacon[1], beacon[2], range_m,
					      range_tab_[table < range_tab_.size() ? table : 0]);
		const auto &ht = height_tab_;
		Acc acc{};
		for (std::size_t i = 0; i < n_; i++) {
			pos_t x = x_[i], y = y_[i], z = z_[i];
			ang_t th = th_[i];
			T::move(x, y, z, th, s_[i], rng_.next(), ms);
			x_[i] = x;
			y_[i] = y;
			z_[i] = z;
			th_[i] = th;
			const wt_t w = reweigh(w_[i], T::range_factor(x, y, z, rs),
					       use_height ? T::height_factor(z, ht) : unit());
			w_[i] = w;
			acc.add(w, x, y, z, th);
		}
		return finish(acc);
	}

	/// Motion only.
	void predict(const Motion &m) noexcept
	{
		const auto ms = T::motion_step(m, pm_);
		for (std::size_t i = 0; i < n_; i++) {
			T::move(x_[i], y_[i], z_[i], th_[i], s_[i], rng_.next(), ms);
		}
		stats_valid_ = false;
	}

	/**
	 * Heading measurement (paper Eq. 4 as a likelihood): reweigh each particle by how well its
	 * θ matches @p theta_meas, spread @p sigma_rad (quantized to the nearest table level).
	 * @return marginal likelihood, as predict_update()
	 */
	double update_heading(double theta_meas, double sigma_rad) noexcept
	{
		const auto &tab = heading_tab_[heading_level(sigma_rad)];
		const ang_t meas = T::ang(theta_meas);
		Acc acc{};
		for (std::size_t i = 0; i < n_; i++) {
			const wt_t w = reweigh(w_[i], T::heading_factor(th_[i], meas, tab), unit());
			w_[i] = w;
			acc.add(w, x_[i], y_[i], z_[i], th_[i]);
		}
		return finish(acc);
	}

	/**
	 * Heading measurement whose value depends on each particle's position (a map lookup per
	 * particle, while the cloud is still wide). @p at(x, y, theta, sigma) returns false where
	 * the map says nothing (factor 1).
	 */
	template <class F> double update_heading_each(F &&at) noexcept
	{
		Acc acc{};
		for (std::size_t i = 0; i < n_; i++) {
			double th_meas = 0, sigma = 0;
			wt_t f = unit();
			if (at(T::pos_m(x_[i]), T::pos_m(y_[i]), th_meas, sigma)) {
				f = T::heading_factor(th_[i], T::ang(th_meas),
						      heading_tab_[heading_level(sigma)]);
			}
			const wt_t w = reweigh(w_[i], f, unit());
			w_[i] = w;
			acc.add(w, x_[i], y_[i], z_[i], th_[i]);
		}
		return finish(acc);
	}

	/**
	 * Give a random share @p share of the particles a new heading from @p draw(x, y) (the
	 * positions, weights and scales stay): the injection step of augmented MCL.
	 * @return how many were redrawn
	 */
	template <class F> std::size_t redraw_headings(double share, F &&draw) noexcept
	{
		if (!(share > 0)) {
			return 0;
		}
		const std::uint32_t thr = share >= 1 ? 0xFFFFFFFFu
						     : static_cast<std::uint32_t>(share * 4294967296.0);
		std::size_t k = 0;
		for (std::size_t i = 0; i < n_; i++) {
			if (rng_.next() < thr) {
				th_[i] = T::ang(draw(T::pos_m(x_[i]), T::pos_m(y_[i])));
				k++;
			}
		}
		stats_valid_ = false;
		return k;
	}

	/// Statistics of the cloud (means and ESS always; variances and scale when @p full).
	const CloudStats &stats(bool full = true) noexcept
	{
		if (!stats_valid_) {
			Acc acc{};
			for (std::size_t i = 0; i < n_; i++) {
				acc.add(w_[i], x_[i], y_[i], z_[i], th_[i]);
			}
			summarize(acc);
		}
		if (full && !stats_full_) {
			second_moments();
		}
		return stats_;
	}

	double ess_fraction() noexcept { return stats(false).ess / static_cast<double>(n_); }

	/**
	 * Systematic resampling (Kitagawa 1996), O(N) and in place: copy counts are computed into
	 * the weight array, then extra copies overwrite the particles that got none. Exactly N
	 * copies are made (exact integer arithmetic in FixedTraits). Copies, not originals, are
	 * jittered with a kernel of @p h times the cloud's spread per dimension (regularized PF),
	 * so duplicates diverge even while the phone stands still. Weights leave uniform.
	 */
	void resample(double h) noexcept
	{
		const CloudStats st = stats(true);
		count_copies();
		const double jx = h * std::sqrt(st.vx), jy = h * std::sqrt(st.vy),
			     jz = h * std::sqrt(st.vz);
		const double R = fx::det::sqrt(st.cos_mean * st.cos_mean + st.sin_mean * st.sin_mean);
		const double sth = R >= 1 ? 0 : (R > 1e-9 ? fx::det::sqrt(-2 * fx::det::log(R)) : 3.0);
		const double jth = h * (sth < 1.0 ? sth : 1.0);
		const double js = h * std::sqrt(st.s_var);
		std::size_t hole = 0;
		for (std::size_t i = 0; i < n_; i++) {
			for (std::uint32_t extra = copies(i); extra > 1; extra--) {
				while (copies(hole) != 0) {
					hole++;
				}
				copy_jittered(hole, i, jx, jy, jz, jth, js);
				set_copies(hole, 1); // taken
			}
		}
		reset_weights();
	}

	/// Distinct particles that survived the last resample().
	std::size_t last_resample_distinct() const noexcept { return last_distinct_; }

private:
	// Weighted sums of one pass over the cloud.
	struct Acc {
		std::uint64_t t = 0;         // fixed: exact Σw
		std::uint64_t w = 0, w2 = 0; // fixed: Σ(w>>8), Σ(w>>8)²
		std::int64_t sx = 0, sy = 0, sz = 0, sc = 0, ss = 0;
		double wd = 0, w2d = 0, dx = 0, dy = 0, dz = 0, dc = 0, ds = 0;

		void add(wt_t wt, pos_t x, pos_t y, pos_t z, ang_t th) noexcept
		{
			if constexpr (kFixed) {
				const std::int64_t w8 = wt >> 8;
				t += wt;
				w += static_cast<std::uint64_t>(w8);
				w2 += static_cast<std::uint64_t>(w8 * w8);
				sx += w8 * (x >> 4);
				sy += w8 * (y >> 4);
				sz += w8 * (z >> 4);
				sc += w8 * fx::cos_q14(th);
				ss += w8 * fx::sin_q14(th);
			} else {
				wd += wt;
				w2d += wt * wt;
				dx += wt * x;
				dy += wt * y;
				dz += wt * z;
				dc += wt * std::cos(th);
				ds += wt * std::sin(th);
			}
		}
	};

	static constexpr wt_t unit() noexcept
	{
		if constexpr (kFixed) {
			return 65535u;
		} else {
			return 1.0;
		}
	}

	// New weight = old × f × h, normalized. Fixed: (w << shift) f h / 2^32 computed as
	// w f h >> (32 − shift), which cannot overflow: w < 2^(32−shift) and f, h < 2^16.
	wt_t reweigh(wt_t w, wt_t f, wt_t h) const noexcept
	{
		if constexpr (kFixed) {
			return static_cast<wt_t>((static_cast<std::uint64_t>(w) * f * h) >> (32 - shift_));
		} else {
			return w * f * h * norm_;
		}
	}

	// Estimate fields from one pass's sums.
	void summarize(const Acc &a) noexcept
	{
		if constexpr (kFixed) {
			const double wq = static_cast<double>(a.w);
			stats_.w_sum = static_cast<double>(a.t);
			stats_.ess = a.w2 > 0 ? wq * wq / static_cast<double>(a.w2) : 0.0;
			const double inv = a.w > 0 ? 1.0 / wq : 0.0;
			// x >> 4 floors: add half its step back
			stats_.mx = static_cast<double>(a.sx) * inv / 4096.0 + 0.5 / 4096.0;
			stats_.my = static_cast<double>(a.sy) * inv / 4096.0 + 0.5 / 4096.0;
			stats_.mz = static_cast<double>(a.sz) * inv / 4096.0 + 0.5 / 4096.0;
			stats_.cos_mean = static_cast<double>(a.sc) * inv / fx::kTrigOne;
			stats_.sin_mean = static_cast<double>(a.ss) * inv / fx::kTrigOne;
		} else {
			stats_.w_sum = a.wd;
			stats_.ess = a.w2d > 0 ? a.wd * a.wd / a.w2d : 0.0;
			const double inv = a.wd > 0 ? 1.0 / a.wd : 0.0;
			stats_.mx = a.dx * inv;
			stats_.my = a.dy * inv;
			stats_.mz = a.dz * inv;
			stats_.cos_mean = a.dc * inv;
			stats_.sin_mean = a.ds * inv;
		}
		stats_valid_ = true;
		stats_full_ = false;
	}

	// After a reweighing pass: statistics, normalization for the next pass, and the
	// measurement's marginal likelihood.
	double finish(const Acc &a) noexcept
	{
		summarize(a);
		double lik;
		if constexpr (kFixed) {
			// Σw' = 2^shift (65535²/2^32) Σ w F H for factors F, H in (0, 1].
			lik = static_cast<double>(a.t) / static_cast<double>(prev_total_) /
			      static_cast<double>(1ull << shift_) * (4294967296.0 / (65535.0 * 65535.0));
			if (a.t == 0) {
				// The measurement contradicted every particle beyond integer range.
				reset_weights();
				return 0;
			}
			prev_total_ = a.t;
			shift_ = 0;
			while (shift_ < 31 && (a.t << (shift_ + 1)) <= 0xFFFFFFFFull) {
				shift_++;
			}
		} else {
			lik = a.wd; // norm_ made the previous total 1
			if (!(a.wd > 0)) {
				reset_weights();
				return 0;
			}
			norm_ = 1.0 / a.wd;
		}
		return lik > 1 ? 1 : lik;
	}

	void second_moments() noexcept
	{
		double sw = 0, vx = 0, vy = 0, vz = 0, sm = 0, s2 = 0;
		for (std::size_t i = 0; i < n_; i++) {
			const double w = static_cast<double>(w_[i]);
			const double dx = T::pos_m(x_[i]) - stats_.mx;
			const double dy = T::pos_m(y_[i]) - stats_.my;
			const double dz = T::pos_m(z_[i]) - stats_.mz;
			const double s = T::scl_d(s_[i]);
			sw += w;
			vx += w * dx * dx;
			vy += w * dy * dy;
			vz += w * dz * dz;
			sm += w * s;
			s2 += w * s * s;
		}
		if (sw > 0) {
			stats_.vx = vx / sw;
			stats_.vy = vy / sw;
			stats_.vz = vz / sw;
			stats_.s_mean = sm / sw;
			stats_.s_var = s2 / sw - stats_.s_mean * stats_.s_mean;
			stats_.s_var = stats_.s_var < 0 ? 0 : stats_.s_var;
		}
		stats_full_ = true;
	}

	// Copy counts of systematic resampling into w_. Fixed: with T = Σw < 2^32, pointer k sits
	// at k T + ⌊u T / 2^32⌋ and particle i owns [N cum_{i−1}, N cum_i): pointers are exactly T
	// apart and the intervals exactly N w_i wide, so the counts are exact and sum to N.
	void count_copies() noexcept
	{
		last_distinct_ = 0;
		std::size_t k = 0;
		if constexpr (kFixed) {
			const std::uint64_t T_ = total(), N = n_;
			std::uint64_t ptr = (static_cast<std::uint64_t>(rng_.next()) * T_) >> 32;
			std::uint64_t cum = 0;
			for (std::size_t i = 0; i < n_; i++) {
				cum += w_[i];
				const std::uint64_t lim = cum * N;
				std::uint32_t c = 0;
				while (k < n_ && ptr < lim) {
					c++;
					k++;
					ptr += T_;
				}
				w_[i] = c;
				last_distinct_ += c > 0;
			}
		} else {
			const double T_ = total();
			const double step = T_ / static_cast<double>(n_);
			double ptr = rng_.uniform() * step, cum = 0;
			for (std::size_t i = 0; i < n_; i++) {
				cum += w_[i];
				double c = 0;
				while (k < n_ && ptr < cum) {
					c += 1;
					k++;
					ptr += step;
				}
				w_[i] = c;
				last_distinct_ += c > 0;
			}
		}
		// Floating-point rounding (double only) can leave the last pointers unassigned.
		if (k < n_) {
			w_[n_ - 1] += static_cast<wt_t>(n_ - k);
		}
	}

	std::uint32_t copies(std::size_t i) const noexcept
	{
		return static_cast<std::uint32_t>(w_[i]);
	}
	void set_copies(std::size_t i, std::uint32_t c) noexcept { w_[i] = static_cast<wt_t>(c); }

	void copy_jittered(std::size_t dst, std::size_t src, double jx, double jy, double jz,
			   double jth, double js) noexcept
	{
		const std::uint32_t r1 = rng_.next(), r2 = rng_.next();
		const double g1 = Rng::gauss_q12(r1) / double(fx::kGaussOne);
		const double g2 = Rng::gauss_q12(r1 << 12) / double(fx::kGaussOne);
		const double g3 = Rng::gauss_q12(r2) / double(fx::kGaussOne);
		const double g4 = Rng::gauss_q12(r2 << 12) / double(fx::kGaussOne);
		const double g5 = Rng::gauss_q12((r1 >> 20) | (r2 << 24)) / double(fx::kGaussOne);
		x_[dst] = x_[src] + T::pos(jx * g1);
		y_[dst] = y_[src] + T::pos(jy * g2);
		z_[dst] = z_[src] + T::pos(jz * g3);
		th_[dst] = add_angle(th_[src], jth * g4);
		s_[dst] = T::scl(clamp_scale(T::scl_d(s_[src]) + js * g5));
	}

	static ang_t add_angle(ang_t a, double rad) noexcept
	{
		if constexpr (std::is_integral_v<ang_t>) {
			return static_cast<ang_t>(a + T::ang(rad));
		} else {
			return T::ang(a + rad);
		}
	}

	double clamp_scale(double s) const noexcept
	{
		return s < pm_.scale_min ? pm_.scale_min : (s > pm_.scale_max ? pm_.scale_max : s);
	}

	std::size_t n_;
	Rng rng_;
	ProcessModel pm_;
	HeightModel hm_;
	std::vector<pos_t> x_, y_, z_;
	std::vector<ang_t> th_;
	std::vector<scl_t> s_;
	std::vector<wt_t> w_;
	std::vector<typename T::RangeTable> range_tab_;
	typename T::HeightTable height_tab_;
	std::vector<typename T::HeadingTable> heading_tab_;
	int shift_ = 0;                           // fixed: pending normalization shift
	std::uint64_t prev_total_ = 0xFFFFFFFFull; // fixed: the total that shift applies to
	double norm_ = 1.0;                       // double: reciprocal of the previous total
	CloudStats stats_{};
	bool stats_valid_ = false, stats_full_ = false;
	std::size_t last_distinct_ = 0;
};

} // namespace lodestone::pf
