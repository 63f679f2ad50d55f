// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone-world: look at a scenario's world without running the estimator.
//   lodestone-world variation --scenario NAME [--seed S] [--seeds N]   Fig. 7 statistics
//   lodestone-world walk --scenario NAME [--seed S] [--seconds T]   walker and sensor summary
//   lodestone-world map --scenario NAME [--seed S]           field direction/strength, 1 m grid
//   lodestone-world fit-range [--seed S]    fit the measurement-level range model to the radio
//                                           level; prints the body of RangeModel::fitted()
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "radio.hpp"
#include "world.hpp"

using namespace lodestone::world;

namespace
{

int usage()
{
	std::fprintf(
		stderr,
		"usage: lodestone-world variation|walk|map|fit-range --scenario NAME [--seed S] "
		"[--seconds T]\n");
	return 2;
}

} // namespace

// Fit the measurement-level range model to radio-level runs and print it as C++.
int fit_range(unsigned long long seed)
{
	const std::vector<double> dists = {1,  1.5, 2,  3,  4,  5,  6,  8,
					   10, 12,  15, 18, 22, 26, 30, 35};
	const double losses[] = {0, 6, 12, 18, 24};
	const double bias = 0.20, nlos_mean = 0.30;
	RangeModel m;
	const int bins = 14;
	std::vector<std::vector<double>> los(bins);
	std::vector<double> nlos_excess, nlos_hint, pl, pf;
	for (double loss : losses) {
		std::vector<FitLink> links;
		links.reserve(std::size(dists));
		for (double d : dists) {
			links.push_back({d, loss > 0, nlos_mean, loss});
		}
		const FitRun run =
			radio_fit_run(links, 20.0, seed + static_cast<unsigned>(loss), bias);
		for (const auto &x : run.samples) {
			if (!x.nlos) {
				const int b = static_cast<int>(
					std::lround((x.loss_db - m.loss0_db) / m.step_db));
				if (b >= 0 && b < bins) {
					los[static_cast<std::size_t>(b)].push_back(x.error_m);
				}
			}
		}
		for (std::size_t i = 0; i < links.size(); i++) {
			if (run.attempts[i] > 20) {
				pl.push_back(m.path_loss_db(links[i].d_m, loss));
				pf.push_back(1.0 - run.successes[i] / run.attempts[i]);
			}
		}
		if (loss > 0) {
			for (const auto &x : run.samples) {
				nlos_excess.push_back(x.error_m);
				nlos_hint.push_back(x.hint);
			}
		}
	}
	std::vector<double> off(bins, 0), sd(bins, 0);
	double last_off = 0, last_sd = 0.05;
	for (int b = 0; b < bins; b++) {
		const auto &v = los[static_cast<std::size_t>(b)];
		if (v.size() < 50) {
			off[static_cast<std::size_t>(b)] = last_off; // no data here: hold the last
			sd[static_cast<std::size_t>(b)] = last_sd;
			continue;
		}
		double s1 = 0, s2 = 0;
		for (double e : v) {
			s1 += e;
		}
		const double mean = s1 / static_cast<double>(v.size());
		for (double e : v) {
			s2 += (e - mean) * (e - mean);
		}
		last_off = off[static_cast<std::size_t>(b)] = mean;
		last_sd = sd[static_cast<std::size_t>(b)] =
			std::sqrt(s2 / static_cast<double>(v.size() - 1));
	}
	// bins below the first with data take its values
	for (int b = bins - 2; b >= 0; b--) {
		if (los[static_cast<std::size_t>(b)].size() < 50) {
			off[static_cast<std::size_t>(b)] = off[static_cast<std::size_t>(b) + 1];
			sd[static_cast<std::size_t>(b)] = sd[static_cast<std::size_t>(b) + 1];
		}
	}
	// NLOS: lognormal shape by moments (excess = LOS noise + lognormal of mean nlos_mean)
	double e1 = 0, e2 = 0, h1 = 0, h2 = 0;
	for (double e : nlos_excess) {
		e1 += e;
	}
	e1 /= static_cast<double>(nlos_excess.size());
	for (double e : nlos_excess) {
		e2 += (e - e1) * (e - e1);
	}
	e2 /= static_cast<double>(nlos_excess.size());
	const double var_ln = std::fmax(1e-6, e2 - last_sd * last_sd);
	const double shape = std::sqrt(std::log(1 + var_ln / (nlos_mean * nlos_mean)));
	for (double h : nlos_hint) {
		h1 += h;
	}
	h1 /= static_cast<double>(nlos_hint.size());
	for (double h : nlos_hint) {
		h2 += (h - h1) * (h - h1);
	}
	h2 /= static_cast<double>(nlos_hint.size());
	// loss: logistic in path loss, least squares over a grid
	double best = 1e300, l50 = 90, width = 1.5;
	// (a grid over the two parameters; the accumulated steps are the grid)
	// NOLINTNEXTLINE(cert-flp30-c,clang-analyzer-security.FloatLoopCounter)
	for (double a = 60; a <= 110; a += 0.1) {
		// NOLINTNEXTLINE(cert-flp30-c,clang-analyzer-security.FloatLoopCounter)
		for (double w = 0.3; w <= 6; w += 0.1) {
			double err = 0;
			for (std::size_t i = 0; i < pl.size(); i++) {
				const double p = 1 / (1 + std::exp(-(pl[i] - a) / w));
				err += (p - pf[i]) * (p - pf[i]);
			}
			if (err < best) {
				best = err, l50 = a, width = w;
			}
		}
	}
	std::printf("\tm.loss0_db = %.0f;\n\tm.step_db = %.0f;\n\tm.offset_m = {", m.loss0_db,
		    m.step_db);
	for (int b = 0; b < bins; b++) {
		std::printf("%s%.4f", b ? ", " : "", off[static_cast<std::size_t>(b)]);
	}
	std::printf("};\n\tm.std_m = {");
	for (int b = 0; b < bins; b++) {
		std::printf("%s%.4f", b ? ", " : "", sd[static_cast<std::size_t>(b)]);
	}
	std::printf("};\n\tm.nlos_shape = %.3f;\n\tm.l50_db = %.1f;\n\tm.width_db = %.1f;\n", shape,
		    l50, width);
	// the hint: gap = los + nlos + noise, hint = (gap - 6) / 4 (LOS hints clip to 0)
	std::printf("\tm.fp_gap_nlos_db = %.2f;\n\tm.fp_gap_noise_db = %.2f;\n",
		    6 + 4 * h1 - m.fp_gap_los_db, 4 * std::sqrt(h2));
	std::fprintf(stderr, "fit: %zu NLOS samples, mean excess %.3f m, %zu loss points\n",
		     nlos_excess.size(), e1, pl.size());
	return 0;
}

int main(int argc, char **argv)
{
	if (argc < 2) {
		return usage();
	}
	const std::string cmd = argv[1];
	std::string scenario = "cafe";
	unsigned long long seed = 1;
	double seconds = 60;
	unsigned long long seeds = 1;
	for (int i = 2; i + 1 < argc; i += 2) {
		if (!std::strcmp(argv[i], "--scenario")) {
			scenario = argv[i + 1];
		} else if (!std::strcmp(argv[i], "--seed")) {
			seed = std::strtoull(argv[i + 1], nullptr, 10);
		} else if (!std::strcmp(argv[i], "--seeds")) {
			seeds = std::strtoull(argv[i + 1], nullptr, 10);
		} else if (!std::strcmp(argv[i], "--seconds")) {
			seconds = std::strtod(argv[i + 1], nullptr);
		} else {
			return usage();
		}
	}
	try {
		if (cmd == "fit-range") {
			return fit_range(seed);
		}
		const Scenario sc = load_scenario(find_scenario(scenario));
		World w(sc, seed);
		if (cmd == "variation") {
			// --seeds N: pooled over N buildings (seeds seed .. seed + N - 1)
			std::vector<FieldVariation> all;
			for (unsigned long long k = 0; k < seeds; k++) {
				World wk(sc, seed + k);
				all.push_back(
					field_variation(wk.site(), wk.field(), 1.3, seed + k));
			}
			const FieldVariation fv = FieldVariation::pool(all);
			std::printf("%s seed %llu: %zu test points, %zu rods, %zu dipoles\n",
				    sc.name.c_str(), seed, w.site().points().size(),
				    w.field().rods().size(), w.field().dipoles().size());
			for (std::size_t i = 0; i < fv.dist_m.size(); i++) {
				std::printf("  %5.1f m   p50 %6.2f°   p95 %6.2f°\n", fv.dist_m[i],
					    fv.p50_deg[i], fv.p95_deg[i]);
			}
			std::printf("  z 0.7-1.8 m deviation: p50 %.2f°  p95 %.2f°\n", fv.z_p50_deg,
				    fv.z_p95_deg);
			return 0;
		}
		if (cmd == "map") {
			// the horizontal field's direction [deg] and strength [µT] on a 1 m grid
			// NOLINTNEXTLINE(cert-flp30-c,clang-analyzer-security.FloatLoopCounter)
			for (double y = sc.y1 - 0.5; y > sc.y0; y -= 1.0) {
				// NOLINTNEXTLINE(cert-flp30-c,clang-analyzer-security.FloatLoopCounter)
				for (double x = sc.x0 + 0.5; x < sc.x1; x += 1.0) {
					const Vec3 b = w.field().at(x, y, 1.3);
					std::printf("%4.0f/%-3.0f", std::atan2(b.y, b.x) * 57.29578,
						    std::hypot(b.x, b.y));
				}
				std::printf("\n");
			}
			return 0;
		}
		if (cmd == "walk") {
			const Trajectory t = w.walk(0, seconds);
			const auto r = w.ranges(0, t, 0, seconds);
			std::size_t nlos = 0;
			std::vector<double> err;
			for (const auto &x : r) {
				nlos += x.nlos;
				if (x.range_m > 0 && x.range_m < 30) {
					err.push_back(x.range_m - x.true_m - sc.uwb.bias_m);
				}
			}
			std::printf("range error [m] p5 %.3f p25 %.3f p50 %.3f p75 %.3f p95 %.3f\n",
				    percentile(err, 0.05), percentile(err, 0.25),
				    percentile(err, 0.5), percentile(err, 0.75),
				    percentile(err, 0.95));
			std::printf(
				"%s: speed %.2f m/s, %zu stops, %zu ranges (%.1f/s, %.0f%% NLOS)\n",
				sc.name.c_str(), t.speed_mps(), t.stops().size(), r.size(),
				static_cast<double>(r.size()) / seconds,
				100.0 * static_cast<double>(nlos) /
					static_cast<double>(r.empty() ? 1 : r.size()));
			return 0;
		}
	} catch (const ScenarioError &e) {
		std::fprintf(stderr, "lodestone-world: %s\n", e.what());
		return 1;
	}
	return usage();
}
