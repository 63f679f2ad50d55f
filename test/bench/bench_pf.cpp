// SPDX-License-Identifier: BSD-3-Clause
//
// Particle-filter benchmark: the estimator's per-range work — predict_update, then resampling
// or diffusion and the spread refresh exactly as Estimator::on_range decides them — timed for
// ParticleFilter<FixedTraits> and ParticleFilter<DoubleTraits> on one synthetic input, plus a
// baseline loop, all in the same run, so the results are ratios (see test/bench/README.md).
// Prints one JSON object on stdout, one line per step on stderr.
//
//   bench_pf [PARTICLES [UPDATES [ROUNDS]]]   defaults 10000, 600, 7
//
// The input is built from physics, not recorded: a walker on a closed path at hand height
// among six ceiling beacons, VIO displacements rotated and scaled into F_AR by a known θ and s,
// ranges = true distance + Gaussian noise, every 7th with a positive NLOS excess. Both
// arithmetics start from the same particles and consume the same random stream.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "core/particle_filter.hpp"

using namespace lodestone;
using namespace lodestone::pf;

namespace
{

// What the estimator's defaults are (daemon/core/estimator.hpp, EstimatorConfig); repeated
// here because the benchmark drives the filter directly, below the estimator.
constexpr double kEssThreshold = 0.50;
constexpr double kRegularization = 0.55;
constexpr double kDiffuseIntervalS = 1.0;
constexpr int kHeightEvery = 2;
constexpr int kSpreadEvery = 8;
constexpr double kNlosClassProb[] = {0.2, 0.30, 0.40, 0.50}; // class 0: RangeModel{} default

constexpr double kBeacons[][3] = {{0.0, 0.0, 2.4}, {12.0, 0.0, 2.5}, {12.0, 9.0, 2.3},
				  {0.0, 9.0, 2.6}, {6.0, -0.5, 2.0}, {6.0, 9.5, 2.2}};
constexpr std::size_t kBeaconCount = sizeof(kBeacons) / sizeof(kBeacons[0]);
constexpr double kTheta = 0.7;       // true θ_AR→BEAC [rad]
constexpr double kScale = 1 / 0.98;  // true VIO scale (paper §III)
constexpr double kRangeHz = 12.0;    // one range per update, beacons in turn
constexpr double kRangeSigma = 0.05; // [m]
constexpr double kNlosExcess = 0.40; // [m], every 7th range
constexpr std::uint64_t kSeed = 1;

struct Update {
	Motion m;
	double beacon[3];
	double range_m;
	std::size_t cls;
	bool height;
};

struct Truth {
	double x, y, z;
};

// The walker: a 1 m/s loop (a Lissajous figure) around the middle of the room at 1.3 m ± 5 cm.
Truth walker(double t)
{
	return {6.0 + 4.0 * std::sin(0.2 * t), 4.5 + 3.0 * std::sin(0.3 * t + 0.5),
		1.3 + 0.05 * std::sin(1.1 * t)};
}

std::vector<Update> make_input(std::size_t updates, Truth &last)
{
	std::vector<Update> in(updates);
	Rng noise(kSeed + 100);
	const double dt = 1.0 / kRangeHz;
	const double c = std::cos(-kTheta) / kScale, s = std::sin(-kTheta) / kScale;
	Truth prev = walker(0);
	for (std::size_t k = 0; k < updates; k++) {
		const Truth now = walker(static_cast<double>(k + 1) * dt);
		const double bx = now.x - prev.x, by = now.y - prev.y;
		Update &u = in[k];
		// Δ_AR = R(−θ) Δ_BEAC / s: what VIO reports for the true displacement
		u.m.dx = c * bx - s * by;
		u.m.dy = s * bx + c * by;
		u.m.dz = now.z - prev.z;
		u.m.dt = dt;
		const double *b = kBeacons[k % kBeaconCount];
		u.beacon[0] = b[0], u.beacon[1] = b[1], u.beacon[2] = b[2];
		const double d = std::sqrt((now.x - b[0]) * (now.x - b[0]) +
					   (now.y - b[1]) * (now.y - b[1]) +
					   (now.z - b[2]) * (now.z - b[2]));
		const bool nlos = k % 7 == 3;
		u.range_m = d + kRangeSigma * noise.gauss() + (nlos ? kNlosExcess : 0.0);
		u.cls = nlos ? 2 : 0;
		u.height = k % kHeightEvery == 0;
		prev = now;
	}
	last = prev;
	return in;
}

std::vector<RangeModel> range_classes()
{
	std::vector<RangeModel> v;
	for (double pn : kNlosClassProb) {
		RangeModel r{};
		r.nlos_prob = pn;
		v.push_back(r);
	}
	return v;
}

// The cloud a converging estimator holds: around the truth, 0.5 m, 0.3 rad and 5 % wide.
template <class T> ParticleFilter<T> make_filter(std::size_t n)
{
	ParticleFilter<T> pf(n, kSeed, ProcessModel{}, range_classes(), HeightModel{},
			     HeadingModel{});
	Rng init(kSeed + 200);
	const Truth t0 = walker(0);
	for (std::size_t i = 0; i < n; i++) {
		const ParticleD p{t0.x + 0.5 * init.gauss(), t0.y + 0.5 * init.gauss(),
				  0.8 + 0.9 * init.uniform(), kTheta + 0.3 * init.gauss(),
				  1.02 + 0.05 * init.gauss()};
		pf.set(i, p);
	}
	pf.reset_weights();
	return pf;
}

struct Run {
	double seconds = 0;
	std::size_t resamples = 0, diffusions = 0;
	double error_m = 0; // final mean vs the truth
};

// Estimator::on_range's particle work, update by update (daemon/core/estimator.cpp).
template <class T> Run run(ParticleFilter<T> &pf, const std::vector<Update> &in, const Truth &end)
{
	Run r;
	int since_full = 0;
	const auto t0 = std::chrono::steady_clock::now();
	for (const Update &u : in) {
		pf.predict_update(u.m, u.beacon, u.range_m, u.cls, u.height);
		bool resampled = false;
		if (pf.ess_fraction() < kEssThreshold) {
			pf.resample(kRegularization);
			resampled = true;
			r.resamples++;
		} else if (pf.pending_diffusion().dt > kDiffuseIntervalS) {
			pf.diffuse();
			r.diffusions++;
		}
		if (!resampled && ++since_full >= kSpreadEvery) {
			pf.refresh_spread();
			since_full = 0;
		} else if (resampled) {
			since_full = 0;
		}
	}
	const auto t1 = std::chrono::steady_clock::now();
	r.seconds = std::chrono::duration<double>(t1 - t0).count();
	const CloudStats &st = pf.stats();
	r.error_m =
		std::sqrt((st.mx - end.x) * (st.mx - end.x) + (st.my - end.y) * (st.my - end.y) +
			  (st.mz - end.z) * (st.mz - end.z));
	return r;
}

// The least work any range update must do: touch every particle once — squared distance of its
// integer position to the beacon, weight times a factor, the total. No motion, no tables, no
// resampling. On the fixed filter's particle layout.
double baseline(std::vector<ParticleFilter<FixedTraits>::P> &p, const std::vector<Update> &in,
		std::uint64_t &sink)
{
	const auto t0 = std::chrono::steady_clock::now();
	for (const Update &u : in) {
		const std::int32_t bx = FixedTraits::pos(u.beacon[0]),
				   by = FixedTraits::pos(u.beacon[1]),
				   bz = FixedTraits::pos(u.beacon[2]);
		std::uint64_t tot = 0;
		for (auto &q : p) {
			const std::int64_t ex = q.x - bx, ey = q.y - by, ez = q.z - bz;
			const std::uint64_t d2 =
				static_cast<std::uint64_t>(ex * ex + ey * ey + ez * ez);
			const std::uint32_t f =
				static_cast<std::uint32_t>((d2 >> 12) & 0xFFFF) | 1u;
			q.w = static_cast<std::uint32_t>((std::uint64_t{q.w} * f) >> 16) | 1u;
			tot += q.w;
		}
		sink += tot;
	}
	const auto t1 = std::chrono::steady_clock::now();
	return std::chrono::duration<double>(t1 - t0).count();
}

double median(std::vector<double> v)
{
	std::sort(v.begin(), v.end());
	const std::size_t n = v.size();
	return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

long arg(int argc, char **argv, int i, long def)
{
	if (argc <= i) {
		return def;
	}
	char *end = nullptr;
	const long v = std::strtol(argv[i], &end, 10);
	if (*end != '\0' || v <= 0) {
		std::fprintf(stderr, "bench_pf: bad argument '%s'\n", argv[i]);
		std::exit(2);
	}
	return v;
}

} // namespace

int main(int argc, char **argv)
{
	const std::size_t n = static_cast<std::size_t>(arg(argc, argv, 1, 10000));
	const std::size_t updates = static_cast<std::size_t>(arg(argc, argv, 2, 600));
	const int rounds = static_cast<int>(arg(argc, argv, 3, 7));
	if (n > (1u << 17)) {
		std::fprintf(stderr, "bench_pf: at most %u particles\n", 1u << 17);
		return 2;
	}

	Truth end{};
	const std::vector<Update> in = make_input(updates, end);
	std::fprintf(stderr, "bench_pf: %zu particles, %zu updates, %d rounds: building filters\n",
		     n, updates, rounds);
	const ParticleFilter<FixedTraits> fixed0 = make_filter<FixedTraits>(n);
	const ParticleFilter<DoubleTraits> double0 = make_filter<DoubleTraits>(n);
	std::vector<ParticleFilter<FixedTraits>::P> base0(n);
	for (std::size_t i = 0; i < n; i++) {
		const ParticleD p = fixed0.get(i);
		base0[i] = {FixedTraits::pos(p.x),
			    FixedTraits::pos(p.y),
			    fixed0.raw_weight(i),
			    FixedTraits::hgt(p.z),
			    0,
			    0};
	}

	// Rounds interleave the three loops, so a slower stretch of the machine hits all three;
	// each round starts from copies of the same clouds (copied outside the timed loops).
	std::vector<double> tf, td, tb;
	Run rf, rd;
	std::uint64_t sink = 0;
	for (int k = 0; k < rounds; k++) {
		ParticleFilter<FixedTraits> f = fixed0;
		ParticleFilter<DoubleTraits> d = double0;
		std::vector<ParticleFilter<FixedTraits>::P> b = base0;
		rf = run(f, in, end);
		rd = run(d, in, end);
		tb.push_back(baseline(b, in, sink));
		tf.push_back(rf.seconds);
		td.push_back(rd.seconds);
		std::fprintf(
			stderr,
			"bench_pf: round %d/%d: fixed %.1f ms, double %.1f ms, baseline %.1f ms\n",
			k + 1, rounds, rf.seconds * 1e3, rd.seconds * 1e3, tb.back() * 1e3);
	}

	const double pu = static_cast<double>(n) * static_cast<double>(updates);
	const double nf = median(tf) * 1e9 / pu, nd = median(td) * 1e9 / pu,
		     nb = median(tb) * 1e9 / pu;
	std::printf("{\"particles\":%zu,\"updates\":%zu,\"rounds\":%d,\"statistic\":\"median\","
		    "\"fixed_ns_per_particle_update\":%.3f,\"double_ns_per_particle_update\":%.3f,"
		    "\"baseline_ns_per_particle_update\":%.3f,\"double_vs_fixed\":%.3f,"
		    "\"fixed_vs_baseline\":%.3f,\"double_vs_baseline\":%.3f,"
		    "\"fixed_resamples\":%zu,\"double_resamples\":%zu,"
		    "\"fixed_diffusions\":%zu,\"double_diffusions\":%zu,"
		    "\"fixed_final_error_m\":%.3f,\"double_final_error_m\":%.3f,"
		    "\"fixed_bytes_per_particle\":%zu,\"double_bytes_per_particle\":%zu,"
		    "\"baseline_checksum\":%llu}\n",
		    n, updates, rounds, nf, nd, nb, nd / nf, nf / nb, nd / nb, rf.resamples,
		    rd.resamples, rf.diffusions, rd.diffusions, rf.error_m, rd.error_m,
		    ParticleFilter<FixedTraits>::bytes_per_particle(),
		    ParticleFilter<DoubleTraits>::bytes_per_particle(),
		    static_cast<unsigned long long>(sink));
	return 0;
}
