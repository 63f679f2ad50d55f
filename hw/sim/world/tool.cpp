// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone-world: look at a scenario's world without running the estimator.
//   lodestone-world variation --scenario NAME [--seed S]     Fig. 7 statistics of the field
//   lodestone-world walk --scenario NAME [--seed S] [--seconds T]   walker and sensor summary
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "world.hpp"

using namespace lodestone::world;

namespace
{

int usage()
{
	std::fprintf(stderr, "usage: lodestone-world variation|walk|map --scenario NAME [--seed S] "
			     "[--seconds T]\n");
	return 2;
}

} // namespace

int main(int argc, char **argv)
{
	if (argc < 2) {
		return usage();
	}
	const std::string cmd = argv[1];
	std::string scenario = "cafe";
	unsigned long long seed = 1;
	double seconds = 60;
	for (int i = 2; i + 1 < argc; i += 2) {
		if (!std::strcmp(argv[i], "--scenario")) {
			scenario = argv[i + 1];
		} else if (!std::strcmp(argv[i], "--seed")) {
			seed = std::strtoull(argv[i + 1], nullptr, 10);
		} else if (!std::strcmp(argv[i], "--seconds")) {
			seconds = std::atof(argv[i + 1]);
		} else {
			return usage();
		}
	}
	try {
		const Scenario sc = load_scenario(find_scenario(scenario));
		World w(sc, seed);
		if (cmd == "variation") {
			const FieldVariation fv = field_variation(w.site(), w.field(), 1.3, seed);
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
			for (double y = sc.y1 - 0.5; y > sc.y0; y -= 1.0) {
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
			for (const auto &x : r) {
				nlos += x.nlos;
			}
			std::printf("%s: speed %.2f m/s, %zu stops, %zu ranges (%.1f/s, %.0f%% NLOS)\n",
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
