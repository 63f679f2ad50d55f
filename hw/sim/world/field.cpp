// SPDX-License-Identifier: BSD-3-Clause
#include "field.hpp"

#include <cmath>

namespace lodestone::world
{

namespace
{

constexpr double kMu0Over4Pi = 0.1; // [µT·m³/(A·m²)]
constexpr double kDeg = 3.14159265358979323846 / 180.0;
constexpr double kMinR = 0.1; // [m] no closer to a point source than this

} // namespace

MagneticField::MagneticField(const EarthField &e, std::vector<Dipole> dipoles,
			     std::vector<Rod> rods)
    : dipoles_(std::move(dipoles)), rods_(std::move(rods))
{
	const double h = e.total_ut * std::cos(e.inclination_deg * kDeg);
	earth_.x = h * std::cos(e.north_deg * kDeg);
	earth_.y = h * std::sin(e.north_deg * kDeg);
	earth_.z = -e.total_ut * std::sin(e.inclination_deg * kDeg); // points down (north)
}

Vec3 MagneticField::dipole_field(const Dipole &d, double x, double y, double z) noexcept
{
	double rx = x - d.x, ry = y - d.y, rz = z - d.z;
	double r2 = rx * rx + ry * ry + rz * rz;
	if (r2 < kMinR * kMinR) {
		// Inside the object: evaluate on the sphere of kMinR in the same direction.
		const double r = std::sqrt(r2);
		const double f = r > 1e-9 ? kMinR / r : 0;
		rx = r > 1e-9 ? rx * f : kMinR, ry *= f, rz *= f;
		r2 = kMinR * kMinR;
	}
	const double r = std::sqrt(r2);
	const double mr = (d.mx * rx + d.my * ry + d.mz * rz) / r2; // (m·r̂)/r
	const double k = kMu0Over4Pi / (r2 * r);
	return {k * (3 * mr * rx - d.mx), k * (3 * mr * ry - d.my), k * (3 * mr * rz - d.mz)};
}

Vec3 MagneticField::rod_field(const Rod &d, double x, double y, double z) noexcept
{
	double px = x - d.x, py = y - d.y;
	double rho2 = px * px + py * py;
	if (rho2 < d.radius_m * d.radius_m) {
		const double rho = std::sqrt(rho2);
		const double f = rho > 1e-9 ? d.radius_m / rho : 0;
		px = rho > 1e-9 ? px * f : d.radius_m, py *= f;
		rho2 = d.radius_m * d.radius_m;
	}
	// Antiderivatives in h = z - z' (z' from z0 to z1 means h from z - z0 down to z - z1).
	auto f3 = [&](double h) { return h / (rho2 * std::sqrt(rho2 + h * h)); };
	auto f5 = [&](double h) {
		const double r2 = rho2 + h * h;
		return h * (3 * rho2 + 2 * h * h) / (3 * rho2 * rho2 * r2 * std::sqrt(r2));
	};
	auto g5 = [&](double h) {
		const double r2 = rho2 + h * h;
		return -1.0 / (3 * r2 * std::sqrt(r2));
	};
	const double h1 = z - d.z0, h2 = z - d.z1;
	const double i3 = f3(h1) - f3(h2), i5 = f5(h1) - f5(h2), j5 = g5(h1) - g5(h2);
	const double lr = d.lx * px + d.ly * py;
	return {kMu0Over4Pi * (3 * lr * px * i5 - d.lx * i3),
		kMu0Over4Pi * (3 * lr * py * i5 - d.ly * i3), kMu0Over4Pi * 3 * lr * j5};
}

Vec3 MagneticField::at(double x, double y, double z) const noexcept
{
	Vec3 b = earth_;
	for (const auto &d : dipoles_) {
		const Vec3 v = dipole_field(d, x, y, z);
		b.x += v.x, b.y += v.y, b.z += v.z;
	}
	for (const auto &r : rods_) {
		const Vec3 v = rod_field(r, x, y, z);
		b.x += v.x, b.y += v.y, b.z += v.z;
	}
	return b;
}

double MagneticField::direction(double x, double y, double z) const noexcept
{
	const Vec3 b = at(x, y, z);
	return std::atan2(b.y, b.x);
}

void MagneticField::move_group(int group, double dx, double dy, double turn_rad)
{
	jitter_group(group, [&](double, double, double &ox, double &oy, double &turn) {
		ox = dx, oy = dy, turn = turn_rad;
	});
}

} // namespace lodestone::world
