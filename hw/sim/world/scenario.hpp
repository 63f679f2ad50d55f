// SPDX-License-Identifier: BSD-3-Clause
//
// A scenario: one building floor as the simulation sees it — outline, UWB beacons, walls and
// pillars (which make links NLOS and which walkers go around), test points, the magnetic
// field's sources, and the parameters of the walkers, their phones' VIO and magnetometers and
// their tags' ranging. Read from a small line-oriented text file (scenarios/*.scn, format in
// hw/sim/world/README.md), so a site is described, reviewed and diffed as text.
//
// Everything here is description: no randomness is drawn and nothing moves. World (world.hpp)
// turns a Scenario and a seed into a field, walkers and sensor streams.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace lodestone::world
{

/// A problem in a scenario file, naming file and line: "cafe.scn:12: beacon: expected 4 numbers".
class ScenarioError : public std::runtime_error
{
      public:
	using std::runtime_error::runtime_error;
};

struct BeaconSpec {
	std::uint32_t id;
	double x, y, z; ///< [m] F_BEAC, z up from the floor
};

/// A vertical panel standing on the floor. A radio link whose straight line passes through it
/// below its top is NLOS; a walker cannot cross it.
struct Wall {
	double x0, y0, x1, y1; ///< [m]
	double height_m;       ///< top above the floor
	double nlos_mean_m;    ///< mean of the positive range bias it adds (lognormal)
	double loss_db;        ///< extra attenuation through it
};

/// A round pillar from floor to ceiling: blocks links that pass within its radius, and walkers.
struct Pillar {
	double x, y, radius_m;
	double nlos_mean_m, loss_db;
};

/// A point source of field: a magnetic dipole (furniture, appliances, structural nodes).
struct Dipole {
	double x, y, z;    ///< [m]
	double mx, my, mz; ///< moment [A·m²]
	int group;         ///< sources of one group move together (World::move_group)
};

/// A vertical rod from z0 to z1 magnetized horizontally with moment per length (lx, ly)
/// [A·m²/m]: steel columns, studs, shelving uprights. Its field changes little with height
/// inside its span (paper Fig. 7a) but strongly across the floor.
struct Rod {
	double x, y, z0, z1;
	double lx, ly;
	double radius_m; ///< field is evaluated no closer than this to the axis
	int group;
};

/// Sources drawn at random per seed: @c count of them uniformly over the floor grown by
/// @c margin_m, strength uniform in [min, max] in a random horizontal (rods) or 3-D (dipoles)
/// direction, z uniform in [z0, z1] (dipoles) or spanning [z0, z1] (rods).
struct RandomSources {
	enum Kind : std::uint8_t {
		rods = 0,
		dipoles = 1
	} kind;
	int count;
	double strength_min, strength_max;
	double z0, z1;
	double margin_m;
	double clear_m; ///< at least this far from every walked leg (furniture is not in the aisle)
	int group;
};

struct EarthField {
	double total_ut = 52.0;        ///< |B| [µT] (Pittsburgh: ~52 µT)
	double inclination_deg = 66.0; ///< below the horizontal
	double north_deg = 90.0;       ///< direction of the horizontal field in F_BEAC, from +x
};

struct WalkerParams {
	double speed_kmh_min = 4, speed_kmh_max = 5;   ///< paper §V: normal pace 4-5 km/h
	double stop_s_min = 1, stop_s_max = 3;         ///< paper §V: >= 1 s at each test point
	double height_m_min = 1.1, height_m_max = 1.5; ///< phone above the floor
	double max_leg_m = 9;                          ///< test points further apart are not linked
	int mapping = 2;                               ///< walkers that build the map
	double mapping_s = 180;                        ///< ... for this long each
	double test_s = 120;                           ///< the walker whose stops are fresh starts
	double skip_s = 10;          ///< location errors counted after this (convergence)
	double look_deg = 25;        ///< std of looking around at a stop
	double camera_down_deg = 25; ///< mean tilt of the camera below the horizon
};

/// VIO errors (paper §III).
struct VioParams {
	double rate_hz = 60;
	double scale_mean = 0.98, scale_sigma = 0.05; ///< distance reads N(0.98 δd, (0.05 δd)²)
	double drift_deg_sqrt_s = 0.17; ///< σθ: heading error N(0, δt σθ²); Fig. 2a (5 m in 200 m)
	double turn_error = 0.01;       ///< gyro scale error σ: heading error per radian turned
	double jumps_per_min = 0.2; ///< relocalization / loop-closure jumps (Fig. 2d)
	double jump_m_min = 0.3, jump_m_max = 1.2;
	double jitter_m = 0.002;      ///< white position noise per sample
	double attitude_deg = 0.3;    ///< white noise on the reported attitude, per axis
	double start_limited_s = 0.3; ///< tracking "limited" at session start
	double restarts_per_min = 0;  ///< AR session restarts: a new F_AR at the phone
};

struct MagParams {
	double rate_hz = 50;
	double noise_ut = 0.4; ///< per axis
	/// Residual hard-iron offset after the phone's calibration [µT]: the tag, its Pi Zero and
	/// battery are clipped to the phone, and calibration tracks them only partly.
	double hard_iron_ut_min = 0.5, hard_iron_ut_max = 3.0;
	double soft_iron = 0.02; ///< std of the residual soft-iron / scale matrix's entries
};

/// Sources of a group that move between visits (chairs, carts, a rearranged shelf): each moves
/// by up to @c max_m and turns by up to @c turn_deg whenever World::rearrange() is called.
struct Movable {
	int group;
	double max_m;
	double turn_deg;
};

struct UwbParams {
	double rate_hz = 12;  ///< exchange attempts per tag [1/s] (paper hardware: ~12)
	double bias_m = 0.20; ///< antenna-delay bias of the hardware (slam3d data: +0.2 m)
	double body_nlos_mean_m = 0.15; ///< the walker's own body between phone and beacon
	double body_loss_db = 6;
	double body_angle_deg = 120; ///< beacons further than this from the camera's facing
	double garbage_prob = 0.002; ///< absurd values (as in the recordings: ±6.1e6 m, negative)
};

struct Point2 {
	double x, y;
};

struct Scenario {
	std::string name, about, file;
	double x0 = 0, y0 = 0, x1 = 10, y1 = 10; ///< floor outline [m]
	double ceiling_m = 2.8;
	std::vector<BeaconSpec> beacons;
	std::vector<Wall> walls;
	std::vector<Pillar> pillars;
	std::vector<Point2> points;
	EarthField earth;
	std::vector<Dipole> dipoles;
	std::vector<Rod> rods;
	std::vector<RandomSources> random;
	std::vector<Movable> movable;
	WalkerParams walkers;
	VioParams vio;
	MagParams mag;
	UwbParams uwb;
	/// The site's lodestoned configuration, as its installer would write it (key, value):
	/// `gateway estimator.height_center_m 1.25`.
	std::vector<std::pair<std::string, std::string>> gateway;
	// Phone-level faults, for service tests (room-badmag): the magnetometer reads the field
	// rotated by this much about the vertical.
	double mag_rotation_deg = 0;
	bool idle = false; ///< the walker stands still at the first test point

	double area_m2() const
	{
		return (x1 - x0) * (y1 - y0);
	}
};

/// Parse scenario text. @p file names the source in errors. @throws ScenarioError
Scenario parse_scenario(const std::string &text, const std::string &file);

/// Read and parse a file. @throws ScenarioError (also when it cannot be read)
Scenario load_scenario(const std::string &path);

/// Names of the scenarios shipped in scenarios/ (cafe, office, large, room, ...).
std::vector<std::string> scenario_names();

/**
 * The path of a scenario given by name (looked up in $LODESTONE_SCENARIOS, the source tree,
 * then the installed data directory) or by path (anything with a '/' or ending ".scn").
 * @throws ScenarioError when it does not exist
 */
std::string find_scenario(const std::string &name_or_path);

} // namespace lodestone::world
