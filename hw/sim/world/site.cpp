// SPDX-License-Identifier: BSD-3-Clause
#include "site.hpp"

#include <cmath>

namespace lodestone::world
{

namespace
{

// Parameter u along p->q where it crosses segment a-b, or -1.
double cross_u(double px, double py, double qx, double qy, double ax, double ay, double bx,
	       double by)
{
	const double rx = qx - px, ry = qy - py, sx = bx - ax, sy = by - ay;
	const double den = rx * sy - ry * sx;
	if (std::fabs(den) < 1e-12) {
		return -1;
	}
	const double u = ((ax - px) * sy - (ay - py) * sx) / den;
	const double v = ((ax - px) * ry - (ay - py) * rx) / den;
	return (u >= 0 && u <= 1 && v >= 0 && v <= 1) ? u : -1;
}

// Distance from point c to segment p-q.
double seg_dist(double px, double py, double qx, double qy, double cx, double cy)
{
	const double rx = qx - px, ry = qy - py;
	const double l2 = rx * rx + ry * ry;
	double u = l2 > 0 ? ((cx - px) * rx + (cy - py) * ry) / l2 : 0;
	u = u < 0 ? 0 : (u > 1 ? 1 : u);
	const double dx = px + u * rx - cx, dy = py + u * ry - cy;
	return std::sqrt(dx * dx + dy * dy);
}

} // namespace

Site::Site(const Scenario &sc) : sc_(sc)
{
	for (const auto &p : sc.points) {
		bool ok = on_floor(p.x, p.y);
		for (const auto &w : sc.walls) {
			ok = ok && seg_dist(w.x0, w.y0, w.x1, w.y1, p.x, p.y) > clearance_m;
		}
		for (const auto &pl : sc.pillars) {
			ok = ok && std::hypot(p.x - pl.x, p.y - pl.y) > pl.radius_m + clearance_m;
		}
		if (ok) {
			points_.push_back(p);
		}
	}
	const std::size_t n = points_.size();
	graph_.assign(n, {});
	for (std::size_t i = 0; i < n; i++) {
		for (std::size_t j = i + 1; j < n; j++) {
			const double d = std::hypot(points_[i].x - points_[j].x,
						    points_[i].y - points_[j].y);
			if (d <= sc.walkers.max_leg_m && walkable(points_[i], points_[j])) {
				graph_[i].push_back(static_cast<int>(j));
				graph_[j].push_back(static_cast<int>(i));
			}
		}
	}
	// One connected graph, or some walker could never reach some point.
	std::vector<char> seen(n, 0);
	std::vector<std::size_t> stack;
	std::size_t reached = 0;
	if (n > 0) {
		stack.push_back(0);
		seen[0] = 1;
	}
	while (!stack.empty()) {
		const std::size_t i = stack.back();
		stack.pop_back();
		reached++;
		for (int j : graph_[i]) {
			if (!seen[static_cast<std::size_t>(j)]) {
				seen[static_cast<std::size_t>(j)] = 1;
				stack.push_back(static_cast<std::size_t>(j));
			}
		}
	}
	if (n < 2 || reached != n) {
		throw ScenarioError(sc.file + ": the " + std::to_string(n) +
				    " usable test points do not form one connected walk graph (" +
				    std::to_string(reached) +
				    " reachable from the first; legs are at most max_leg_m and "
				    "cross no wall)");
	}
}

double Site::distance_to_paths(double x, double y) const noexcept
{
	double best = 1e300;
	for (std::size_t i = 0; i < points_.size(); i++) {
		for (int j : graph_[i]) {
			const Point2 &a = points_[i], &b = points_[static_cast<std::size_t>(j)];
			best = std::fmin(best, seg_dist(a.x, a.y, b.x, b.y, x, y));
		}
	}
	return best;
}

bool Site::on_floor(double x, double y) const noexcept
{
	if (x < sc_.x0 || x > sc_.x1 || y < sc_.y0 || y > sc_.y1) {
		return false;
	}
	for (const auto &p : sc_.pillars) {
		if (std::hypot(x - p.x, y - p.y) < p.radius_m) {
			return false;
		}
	}
	return true;
}

Obstruction Site::link(const Vec3 &a, const Vec3 &b) const noexcept
{
	Obstruction o;
	for (const auto &w : sc_.walls) {
		const double u = cross_u(a.x, a.y, b.x, b.y, w.x0, w.y0, w.x1, w.y1);
		if (u >= 0 && a.z + u * (b.z - a.z) < w.height_m) {
			o.count++;
			o.nlos_mean_m += w.nlos_mean_m;
			o.loss_db += w.loss_db;
		}
	}
	for (const auto &p : sc_.pillars) {
		if (seg_dist(a.x, a.y, b.x, b.y, p.x, p.y) < p.radius_m) {
			o.count++;
			o.nlos_mean_m += p.nlos_mean_m;
			o.loss_db += p.loss_db;
		}
	}
	return o;
}

bool Site::walkable(const Point2 &a, const Point2 &b) const noexcept
{
	for (const auto &w : sc_.walls) {
		if (cross_u(a.x, a.y, b.x, b.y, w.x0, w.y0, w.x1, w.y1) >= 0) {
			return false;
		}
		// do not brush along a wall's end either
		if (seg_dist(a.x, a.y, b.x, b.y, w.x0, w.y0) < 0.5 * clearance_m ||
		    seg_dist(a.x, a.y, b.x, b.y, w.x1, w.y1) < 0.5 * clearance_m) {
			return false;
		}
	}
	for (const auto &p : sc_.pillars) {
		if (seg_dist(a.x, a.y, b.x, b.y, p.x, p.y) < p.radius_m + clearance_m) {
			return false;
		}
	}
	return true;
}

} // namespace lodestone::world
