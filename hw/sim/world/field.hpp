// SPDX-License-Identifier: BSD-3-Clause
//
// The magnetic field of a floor: the earth's field plus the fields of steel and iron in the
// building, modelled as point dipoles and vertical rods with horizontal magnetization.
//
//   dipole  B = μ0/4π · (3 (m·r̂) r̂ − m) / r³                       (Jackson, Classical
//           Electrodynamics, Eq. 5.56)
//   rod     the dipole field integrated along a vertical line z0..z1 of moment density λ
//           (horizontal): with ρ the horizontal offset from the axis and h = z − z',
//             B_h = μ0/4π [3 (λ·ρ) ρ ∫ dz'/r⁵ − λ ∫ dz'/r³],  B_z = μ0/4π 3 (λ·ρ) ∫ h dz'/r⁵
//           in closed form (∫ dh/r³ = h/(ρ² r), ∫ dh/r⁵ = h (3ρ² + 2h²)/(3ρ⁴ r³),
//           ∫ h dh/r⁵ = −1/(3 r³)); an infinitely long rod gives the 2-D line-dipole field
//           μ0/2π (2 (λ·ρ̂) ρ̂ − λ)/ρ².
// μ0/4π = 1e-7 T·m/A = 0.1 µT·m³/(A·m²). Units: metres, µT, A·m² (A·m²/m for rods).
//
// Pure: a value type, no randomness (World draws random sources), thread-safe reads.
#pragma once

#include <cmath>
#include <vector>

#include "scenario.hpp"

namespace lodestone::world
{

struct Vec3 {
	double x = 0, y = 0, z = 0;
};

class MagneticField
{
      public:
	MagneticField() = default;
	MagneticField(const EarthField &earth, std::vector<Dipole> dipoles, std::vector<Rod> rods);

	/// The field at (x, y, z) in F_BEAC [µT].
	Vec3 at(double x, double y, double z) const noexcept;

	/// Direction of the horizontal field at (x, y, z), from +x [rad].
	double direction(double x, double y, double z) const noexcept;

	/// Move every source of @p group by (dx, dy) and turn its moment by @p turn_rad about the
	/// vertical (a rearranged shelf: paper §V-A2).
	void move_group(int group, double dx, double dy, double turn_rad);

	/// Move each source of @p group on its own — chairs and carts go their own ways:
	/// @p move(x, y, dx, dy, turn) is called with each source's position and sets its move.
	template <class F> void jitter_group(int group, F &&move)
	{
		auto apply = [&](double &x, double &y, double &mx, double &my) {
			double dx, dy, turn;
			move(x, y, dx, dy, turn);
			const double c = std::cos(turn), s = std::sin(turn);
			const double nx = c * mx - s * my, ny = s * mx + c * my;
			x += dx, y += dy, mx = nx, my = ny;
		};
		for (auto &d : dipoles_) {
			if (d.group == group) {
				apply(d.x, d.y, d.mx, d.my);
			}
		}
		for (auto &r : rods_) {
			if (r.group == group) {
				apply(r.x, r.y, r.lx, r.ly);
			}
		}
	}

	const Vec3 &earth() const noexcept
	{
		return earth_;
	}
	const std::vector<Dipole> &dipoles() const noexcept
	{
		return dipoles_;
	}
	const std::vector<Rod> &rods() const noexcept
	{
		return rods_;
	}

	/// The field of one dipole / rod alone (tests; the sum above is these plus the earth).
	static Vec3 dipole_field(const Dipole &d, double x, double y, double z) noexcept;
	static Vec3 rod_field(const Rod &r, double x, double y, double z) noexcept;

      private:
	Vec3 earth_;
	std::vector<Dipole> dipoles_;
	std::vector<Rod> rods_;
};

} // namespace lodestone::world
