// SPDX-License-Identifier: BSD-3-Clause
//
// The evaluation's outputs: summary JSON, the data behind the plots, the printed table and
// the goals (the "must show" list). The paper's numbers are quoted from PAPER.md §V.
#include <algorithm>
#include <cmath>
#include <iterator>
#include <string>

#include "eval/eval.hpp"

namespace lodestone::eval
{

namespace
{

using world::percentile;

// The paper's numbers per site (§V-B, §V-C, Figs. 9 and 10); NAN where it gives none.
struct Paper {
	double location_p80_m, heading_p80_deg[kMapKinds], map_std_p50_deg, map_std_p95_deg;
};
Paper paper_for(const std::string &site)
{
	if (site == "cafe") {
		return {0.27, {11.0, NAN, 54.0}, 5.3, 20.3};
	}
	if (site == "office") {
		return {0.46, {12.5, NAN, 30.0}, 2.0, 10.0};
	}
	return {NAN, {NAN, NAN, NAN}, NAN, NAN};
}

void num(FILE *f, double v)
{
	if (std::isfinite(v)) {
		std::fprintf(f, "%.4f", v);
	} else {
		std::fprintf(f, "null");
	}
}

void array(FILE *f, const std::vector<double> &v, int decimals = 4)
{
	std::fprintf(f, "[");
	for (std::size_t i = 0; i < v.size(); i++) {
		std::fprintf(f, "%s%.*f", i ? "," : "", decimals, v[i]);
	}
	std::fprintf(f, "]");
}

std::string escape(const std::string &s)
{
	std::string o;
	for (char c : s) {
		if (c == '"' || c == '\\') {
			o += '\\';
		}
		o += c;
	}
	return o;
}

double p80(const std::vector<double> &v)
{
	return v.empty() ? NAN : percentile(v, 0.80);
}

std::vector<double> finite(const std::vector<double> &v)
{
	std::vector<double> o;
	std::copy_if(v.begin(), v.end(), std::back_inserter(o),
		     [](double x) { return std::isfinite(x); });
	return o;
}

// pooled heading errors of the sites the paper evaluates (cafe, office) — or all when neither
std::vector<double> pooled_heading(const Result &r, int kind)
{
	std::vector<double> v, all;
	for (const auto &s : r.sites) {
		const auto &h = s.heading_err_deg[kind];
		all.insert(all.end(), h.begin(), h.end());
		if (s.name == "cafe" || s.name == "office") {
			v.insert(v.end(), h.begin(), h.end());
		}
	}
	return v.empty() ? all : v;
}

} // namespace

std::vector<Goal> goals(const Result &r)
{
	std::vector<Goal> g;
	auto add = [&](const std::string &n, double v, double lim, bool at_most) {
		const bool ok = std::isfinite(v) && (at_most ? v <= lim : v >= lim);
		g.push_back({n, v, lim, at_most, ok});
	};
	std::vector<double> fix;
	for (const auto &s : r.sites) {
		if (s.name == "cafe") {
			add("cafe location_p80_m", p80(s.loc_err_m), 0.27, true);
		}
		if (s.name == "office") {
			add("office location_p80_m", p80(s.loc_err_m), 0.46, true);
		}
		fix.insert(fix.end(), s.fix_s.begin(), s.fix_s.end());
	}
	const double h30 = p80(pooled_heading(r, grid30)), h300 = p80(pooled_heading(r, grid300)),
		     hc = p80(pooled_heading(r, constant));
	add("heading_p80_deg grid30", h30, 11.7, true);
	add("heading_p80_deg constant", hc, 25.0, false);
	// the 3 m grid lies between the other two
	g.push_back({"heading_p80_deg grid300 between grid30 and constant", h300, h30, false,
		     h300 >= h30 && h300 <= hc});
	add("time_to_fix_p80_s", p80(fix), 2.0, true);
	// An AR session restart (a new F_AR) while the phone is tracked keeps its heading: a
	// second later it is to be no worse than a fresh start's on the 30 cm map (the paper's
	// 11.7°), where a θ started over is uniform (p80 144°). Only sites that simulate them.
	std::vector<double> restart;
	for (const auto &s : r.sites) {
		restart.insert(restart.end(), s.restart_heading_err_deg.begin(),
			       s.restart_heading_err_deg.end());
	}
	if (!restart.empty()) {
		add("restart_heading_p80_deg", p80(restart), 11.7, true);
	}
	for (const auto &s : r.sites) {
		// Fig. 7 (§V-A1): across 30 cm, <= 3° for half of the pairs, 3-12° for the worst 5 %
		const double v50 = s.variation.at(0.3, false), v95 = s.variation.at(0.3, true);
		add(s.name + " variation_30cm_p50_deg", v50, 3.0, true);
		g.push_back({s.name + " variation_30cm_p95_deg in [3, 12]", v95, 12.0, true,
			     v95 >= 3.0 && v95 <= 12.0});
		// Fig. 7a: over device heights 0.7-1.8 m "the z-deviation is generally within 5°"
		// (generally: the typical location, the median)
		add(s.name + " variation_z_p50_deg", s.variation.z_p50_deg, 5.0, true);
	}
	return g;
}

void write_json(const Result &r, const Options &opt, FILE *f)
{
	std::fprintf(f, "{\n  \"fidelity\": \"%s\",\n  \"seeds\": %d,\n  \"first_seed\": %llu,\n",
		     r.radio ? "radio" : "measurement", r.seeds,
		     static_cast<unsigned long long>(opt.first_seed));
	std::fprintf(f, "  \"acquire_s\": %.2f,\n  \"wall_s\": %.1f,\n  \"sites\": {\n",
		     opt.acquire_s, r.wall_s);
	for (std::size_t i = 0; i < r.sites.size(); i++) {
		const SiteResult &s = r.sites[i];
		const Paper p = paper_for(s.name);
		std::fprintf(f, "    \"%s\": {\n", escape(s.name).c_str());
		std::fprintf(f, "      \"area_m2\": %.1f, \"beacons\": %zu,\n", s.area_m2,
			     s.beacons);
		const bool radio = !s.seeds.empty() && s.seeds.front().radio;
		std::fprintf(
			f, "      \"ranges_from\": \"%s\",\n",
			radio     ? "radio"
			: r.radio ? "measurement (more beacons than a tag lists: TWR_MAX_BEACONS)"
				  : "measurement");
		std::fprintf(f, "      \"location_p50_m\": ");
		num(f, s.loc_err_m.empty() ? NAN : percentile(s.loc_err_m, 0.5));
		std::fprintf(f, ", \"location_p80_m\": ");
		num(f, p80(s.loc_err_m));
		std::fprintf(f, ", \"location_p95_m\": ");
		num(f, s.loc_err_m.empty() ? NAN : percentile(s.loc_err_m, 0.95));
		std::fprintf(f, ", \"location_samples\": %zu,\n", s.loc_err_m.size());
		std::fprintf(f, "      \"location_all_p80_m\": ");
		num(f, p80(s.loc_err_all_m));
		std::fprintf(f, ", \"location_2d_p80_m\": ");
		num(f, p80(s.loc_err_2d_m));
		std::fprintf(f, ",\n      \"heading_p80_deg\": {");
		for (int k = 0; k < kMapKinds; k++) {
			std::fprintf(f, "%s\"%s\": ", k ? ", " : "", map_kind_name(k));
			num(f, p80(s.heading_err_deg[k]));
		}
		std::fprintf(f, "},\n      \"heading_p50_deg\": {");
		for (int k = 0; k < kMapKinds; k++) {
			std::fprintf(f, "%s\"%s\": ", k ? ", " : "", map_kind_name(k));
			num(f, s.heading_err_deg[k].empty()
				       ? NAN
				       : percentile(s.heading_err_deg[k], 0.5));
		}
		std::fprintf(f, "},\n      \"heading_all_p80_deg\": {");
		for (int k = 0; k < kMapKinds; k++) {
			std::fprintf(f, "%s\"%s\": ", k ? ", " : "", map_kind_name(k));
			num(f, p80(s.heading_err_all_deg[k]));
		}
		std::fprintf(
			f,
			"},\n      \"fresh_starts\": %d, \"starts_on_map\": %d, \"no_fix\": %d,\n",
			s.starts, s.starts_on_map, s.no_fix);
		std::fprintf(f, "      \"time_to_fix_p50_s\": ");
		num(f, s.fix_s.empty() ? NAN : percentile(s.fix_s, 0.5));
		std::fprintf(f, ", \"time_to_fix_p80_s\": ");
		num(f, p80(s.fix_s));
		std::fprintf(f, ",\n      \"variation_30cm_p50_deg\": ");
		num(f, s.variation.at(0.3, false));
		std::fprintf(f, ", \"variation_30cm_p95_deg\": ");
		num(f, s.variation.at(0.3, true));
		std::fprintf(f, ", \"variation_1m_p95_deg\": ");
		num(f, s.variation.at(1.0, true));
		std::fprintf(f, ",\n      \"variation_12m_p50_deg\": ");
		num(f, s.variation.at(12.0, false));
		std::fprintf(f, ", \"variation_z_p50_deg\": ");
		num(f, s.variation.z_p50_deg);
		std::fprintf(f, ", \"variation_z_p95_deg\": ");
		num(f, s.variation.z_p95_deg);
		std::fprintf(f, ",\n      \"map_std_p50_deg\": ");
		num(f, s.map_std_deg.empty() ? NAN : percentile(s.map_std_deg, 0.5));
		std::fprintf(f, ", \"map_std_p95_deg\": ");
		num(f, s.map_std_deg.empty() ? NAN : percentile(s.map_std_deg, 0.95));
		std::uint64_t ranges = 0, nlos = 0, jumps = 0, restarts = 0;
		for (const auto &x : s.seeds) {
			ranges += x.ranges, nlos += x.ranges_nlos, jumps += x.vio_jumps;
			restarts += x.vio_restarts;
		}
		std::fprintf(f,
			     ",\n      \"ranges\": %llu, \"ranges_nlos_share\": %.3f, "
			     "\"vio_jumps\": %llu, \"vio_restarts\": %llu,\n",
			     static_cast<unsigned long long>(ranges),
			     ranges ? static_cast<double>(nlos) / static_cast<double>(ranges) : 0.0,
			     static_cast<unsigned long long>(jumps),
			     static_cast<unsigned long long>(restarts));
		std::fprintf(f, "      \"restart_heading_p80_deg\": ");
		num(f, p80(s.restart_heading_err_deg));
		std::fprintf(f, ", \"restart_heading_before_p80_deg\": ");
		num(f, p80(finite(s.restart_heading_before_deg)));
		std::fprintf(f, ", \"restart_heading_samples\": %zu,\n",
			     s.restart_heading_err_deg.size());
		std::fprintf(f, "      \"paper\": {\"location_p80_m\": ");
		num(f, p.location_p80_m);
		std::fprintf(f, ", \"heading_p80_deg\": {");
		for (int k = 0; k < kMapKinds; k++) {
			std::fprintf(f, "%s\"%s\": ", k ? ", " : "", map_kind_name(k));
			num(f, p.heading_p80_deg[k]);
		}
		std::fprintf(f, "}, \"map_std_p50_deg\": ");
		num(f, p.map_std_p50_deg);
		std::fprintf(f, ", \"map_std_p95_deg\": ");
		num(f, p.map_std_p95_deg);
		std::fprintf(f, ", \"variation_30cm_p50_deg_max\": 3, "
				"\"variation_30cm_p95_deg_range\": [3, 12]}\n");
		std::fprintf(f, "    }%s\n", i + 1 < r.sites.size() ? "," : "");
	}
	std::fprintf(f, "  },\n  \"pooled\": {\"heading_p80_deg\": {");
	for (int k = 0; k < kMapKinds; k++) {
		std::fprintf(f, "%s\"%s\": ", k ? ", " : "", map_kind_name(k));
		num(f, p80(pooled_heading(r, k)));
	}
	std::vector<double> fix;
	for (const auto &s : r.sites) {
		fix.insert(fix.end(), s.fix_s.begin(), s.fix_s.end());
	}
	std::fprintf(f, "}, \"time_to_fix_p80_s\": ");
	num(f, p80(fix));
	std::fprintf(f,
		     ", \"paper\": {\"heading_p80_deg\": {\"grid30\": 11.8}}},\n  \"goals\": [\n");
	const auto g = goals(r);
	for (std::size_t i = 0; i < g.size(); i++) {
		std::fprintf(f, "    {\"name\": \"%s\", \"value\": ", escape(g[i].name).c_str());
		num(f, g[i].value);
		std::fprintf(f, ", \"limit\": ");
		num(f, g[i].limit);
		std::fprintf(f, ", \"at_most\": %s, \"ok\": %s}%s\n",
			     g[i].at_most ? "true" : "false", g[i].ok ? "true" : "false",
			     i + 1 < g.size() ? "," : "");
	}
	std::fprintf(f, "  ]\n}\n");
}

void write_plot_data(const Result &r, FILE *f)
{
	std::fprintf(f, "{\"fidelity\": \"%s\", \"seeds\": %d, \"sites\": [\n",
		     r.radio ? "radio" : "measurement", r.seeds);
	for (std::size_t i = 0; i < r.sites.size(); i++) {
		const SiteResult &s = r.sites[i];
		const world::Scenario &sc = s.scenario;
		const Paper p = paper_for(s.name);
		std::fprintf(f, "{\"name\": \"%s\", \"about\": \"%s\",\n", escape(s.name).c_str(),
			     escape(s.about).c_str());
		std::fprintf(f, "\"floor\": [%.3f, %.3f, %.3f, %.3f],\n", sc.x0, sc.y0, sc.x1,
			     sc.y1);
		std::fprintf(f, "\"walls\": [");
		for (std::size_t k = 0; k < sc.walls.size(); k++) {
			const auto &w = sc.walls[k];
			std::fprintf(f, "%s[%.2f,%.2f,%.2f,%.2f,%.2f]", k ? "," : "", w.x0, w.y0,
				     w.x1, w.y1, w.height_m);
		}
		std::fprintf(f, "],\n\"pillars\": [");
		for (std::size_t k = 0; k < sc.pillars.size(); k++) {
			const auto &pl = sc.pillars[k];
			std::fprintf(f, "%s[%.2f,%.2f,%.2f]", k ? "," : "", pl.x, pl.y,
				     pl.radius_m);
		}
		std::fprintf(f, "],\n\"beacons\": [");
		for (std::size_t k = 0; k < sc.beacons.size(); k++) {
			std::fprintf(f, "%s[%.2f,%.2f]", k ? "," : "", sc.beacons[k].x,
				     sc.beacons[k].y);
		}
		std::fprintf(f, "],\n\"location_err_m\": ");
		array(f, s.loc_err_m);
		for (int k = 0; k < kMapKinds; k++) {
			std::fprintf(f, ",\n\"heading_err_deg_%s\": ", map_kind_name(k));
			array(f, s.heading_err_deg[k], 3);
		}
		std::fprintf(f, ",\n\"time_to_fix_s\": ");
		array(f, s.fix_s, 3);
		std::fprintf(f, ",\n\"variation\": {\"dist_m\": ");
		array(f, s.variation.dist_m, 2);
		std::fprintf(f, ", \"p50_deg\": ");
		array(f, s.variation.p50_deg, 3);
		std::fprintf(f, ", \"p95_deg\": ");
		array(f, s.variation.p95_deg, 3);
		std::fprintf(f, "},\n\"paper\": {\"location_p80_m\": ");
		num(f, p.location_p80_m);
		std::fprintf(f, ", \"heading_p80_deg_grid30\": ");
		num(f, p.heading_p80_deg[grid30]);
		std::fprintf(f, ", \"heading_p80_deg_constant\": ");
		num(f, p.heading_p80_deg[constant]);
		std::fprintf(f, "},\n\"map_cells\": [");
		// the first seed's 30 cm map (one building)
		const auto &cells =
			s.seeds.empty() ? std::vector<CellOut>{} : s.seeds.front().cells;
		for (std::size_t k = 0; k < cells.size(); k++) {
			const auto &c = cells[k];
			std::fprintf(f, "%s[%.2f,%.2f,%.2f,%.2f]", k ? "," : "", c.x, c.y,
				     c.mean_deg, c.std_deg);
		}
		std::fprintf(f, "]}%s\n", i + 1 < r.sites.size() ? "," : "");
	}
	std::fprintf(f, "]}\n");
}

void print_table(const Result &r, FILE *f)
{
	std::fprintf(f, "\n%-8s %-34s %10s %10s\n", "site", "figure", "simulated", "paper");
	auto row = [&](const std::string &site, const std::string &what, double v, double paper,
		       const char *unit) {
		char a[32], b[32];
		std::snprintf(a, sizeof(a), std::isfinite(v) ? "%.2f%s" : "-", v, unit);
		std::snprintf(b, sizeof(b), std::isfinite(paper) ? "%.2f%s" : "-", paper, unit);
		std::fprintf(f, "%-8s %-34s %10s %10s\n", site.c_str(), what.c_str(), a, b);
	};
	for (const auto &s : r.sites) {
		const Paper p = paper_for(s.name);
		row(s.name, "location p80 (Fig. 9a)", p80(s.loc_err_m), p.location_p80_m, " m");
		row(s.name, "  horizontal only", p80(s.loc_err_2d_m), NAN, " m");
		row(s.name, "heading p80, 30 cm map (Fig. 9b)", p80(s.heading_err_deg[grid30]),
		    p.heading_p80_deg[grid30], "°");
		row(s.name, "heading p80, 3 m map", p80(s.heading_err_deg[grid300]), NAN, "°");
		row(s.name, "heading p80, constant map", p80(s.heading_err_deg[constant]),
		    p.heading_p80_deg[constant], "°");
		row(s.name, "  30 cm map, all starts (off map too)",
		    p80(s.heading_err_all_deg[grid30]), NAN, "°");
		row(s.name, "  starts on the map, share",
		    s.starts ? 100.0 * s.starts_on_map / s.starts : NAN, NAN, "%");
		row(s.name, "time to fix p80", p80(s.fix_s), NAN, " s");
		if (!s.restart_heading_err_deg.empty()) {
			row(s.name, "heading p80 1 s after AR restart",
			    p80(s.restart_heading_err_deg), NAN, "°");
			row(s.name, "  just before the restart",
			    p80(finite(s.restart_heading_before_deg)), NAN, "°");
		}
		row(s.name, "field change 30 cm p50 (Fig. 7b)", s.variation.at(0.3, false), 3, "°");
		row(s.name, "field change 30 cm p95 (Fig. 7c)", s.variation.at(0.3, true), 12, "°");
		row(s.name, "field change 0.7-1.8 m p50 (7a)", s.variation.z_p50_deg, 5, "°");
		row(s.name, "map cell std p50 (Fig. 10)",
		    s.map_std_deg.empty() ? NAN : percentile(s.map_std_deg, 0.5), p.map_std_p50_deg,
		    "°");
		row(s.name, "map cell std p95 (Fig. 10)",
		    s.map_std_deg.empty() ? NAN : percentile(s.map_std_deg, 0.95),
		    p.map_std_p95_deg, "°");
	}
	std::fprintf(f, "(paper field-change columns: the bounds of Fig. 7 — p50 <= 3°, p95 3-12°, "
			"z within ~5°)\n\ngoals:\n");
	for (const auto &g : goals(r)) {
		std::fprintf(f, "  %-4s %-52s %8.3f (limit %s %.3g)\n", g.ok ? "ok" : "MISS",
			     g.name.c_str(), g.value, g.at_most ? "<=" : ">=", g.limit);
	}
}

} // namespace lodestone::eval
