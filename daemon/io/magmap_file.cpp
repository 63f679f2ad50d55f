// SPDX-License-Identifier: BSD-3-Clause
#include "io/magmap_file.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>
#include <unistd.h>
#include <utility>

#include "io/error.hpp"

namespace lodestone::io
{

namespace
{
constexpr const char *kMagic = "lodestone-magmap";
// Version 2 added the device calibrations ("calibrations K" and K "calibration" lines before
// the column line), version 3 the beacon frame ("beacons K" and K "beacon" lines after them);
// version 1 and 2 files still load, without them.
constexpr int kVersion = 3;
constexpr const char *kColumns = "ix,iy,n,c,s,mag,mag2,inc,inc2,sectors,sessions";
constexpr const char *kCalibrationColumns =
	"platform_bias_x,platform_bias_y,platform_bias_z,hard_iron_x,hard_iron_y,hard_iron_z,"
	"observations";
} // namespace

MagMap read_magmap(const std::string &path, std::vector<BeaconPos> *beacons_out)
{
	std::ifstream in(path);
	if (!in) {
		throw InputError(path, 0, "cannot open");
	}
	std::string line;
	std::size_t no = 0;
	auto header = [&](const char *key) {
		if (!std::getline(in, line)) {
			throw InputError(path, no + 1, std::string("missing '") + key + "' line");
		}
		no++;
		const auto sp = line.find(' ');
		if (sp == std::string::npos || line.substr(0, sp) != key) {
			throw InputError(path, no,
					 std::string("expected '") + key + " ...', found '" + line +
						 "'");
		}
		return line.substr(sp + 1);
	};
	const std::string ver = header(kMagic);
	if (ver != "1" && ver != "2" && ver != std::to_string(kVersion)) {
		throw InputError(path, no,
				 "map format version " + ver +
					 " is not supported (this build reads 1 to " +
					 std::to_string(kVersion) + ")");
	}
	MagMap::Params p;
	if (!parse_double(header("cell_m"), p.cell_m) || !(p.cell_m > 0)) {
		throw InputError(path, no, "cell_m: not a positive number");
	}
	unsigned long long levels = 0, version = 0, cells = 0;
	if (!parse_uint(header("levels"), levels) || levels < 1 || levels > 12) {
		throw InputError(path, no, "levels: expected 1..12");
	}
	p.levels = static_cast<int>(levels);
	if (!parse_uint(header("version"), version)) {
		throw InputError(path, no, "version: not a number");
	}
	if (!parse_uint(header("cells"), cells)) {
		throw InputError(path, no, "cells: not a number");
	}
	std::vector<DeviceCalibration> cals;
	std::vector<std::string_view> f;
	if (ver != "1") {
		unsigned long long k = 0;
		if (!parse_uint(header("calibrations"), k) || k > 100000) {
			throw InputError(path, no, "calibrations: expected a count");
		}
		if (k > 0 && (!std::getline(in, line) || (no++, line != kCalibrationColumns))) {
			throw InputError(path, no,
					 std::string("expected the calibration column line '") +
						 kCalibrationColumns + "'");
		}
		for (unsigned long long i = 0; i < k; i++) {
			const std::string row = header("calibration"); // f points into it
			split_csv(row, f);
			double v[7];
			if (f.size() != 7) {
				throw InputError(path, no,
						 "calibration: expected 7 columns, found " +
							 std::to_string(f.size()));
			}
			for (int j = 0; j < 7; j++) {
				if (!parse_double(f[static_cast<std::size_t>(j)], v[j]) ||
				    !std::isfinite(v[j])) {
					throw InputError(path, no,
							 "calibration column " +
								 std::to_string(j + 1) +
								 ": not a number");
				}
			}
			DeviceCalibration c;
			for (int j = 0; j < 3; j++) {
				c.platform_bias[j] = v[j];
				c.hard_iron[j] = v[3 + j];
			}
			c.observations = v[6];
			cals.push_back(c);
		}
	}
	std::vector<BeaconPos> beacons;
	if (ver == "3") {
		unsigned long long k = 0;
		if (!parse_uint(header("beacons"), k) || k > 100000) {
			throw InputError(path, no, "beacons: expected a count");
		}
		for (unsigned long long i = 0; i < k; i++) {
			const std::string row = header("beacon"); // f points into it
			split_csv(row, f);
			unsigned long long id = 0;
			double v[3];
			if (f.size() != 4) {
				throw InputError(path, no,
						 "beacon: expected id,x,y,z, found " +
							 std::to_string(f.size()) + " columns");
			}
			if (!parse_uint(f[0], id) || id > 0xFFFFFFFFull) {
				throw InputError(path, no, "beacon: id is not a 32-bit count");
			}
			for (int j = 0; j < 3; j++) {
				if (!parse_double(f[static_cast<std::size_t>(j) + 1], v[j]) ||
				    !std::isfinite(v[j])) {
					throw InputError(path, no,
							 "beacon column " + std::to_string(j + 2) +
								 ": not a number");
				}
			}
			beacons.push_back({static_cast<std::uint32_t>(id), v[0], v[1], v[2]});
		}
	}
	if (!std::getline(in, line) || (no++, line != kColumns)) {
		throw InputError(path, no,
				 std::string("expected the column line '") + kColumns + "'");
	}
	MagMap map(p);
	for (const auto &c : cals) {
		map.add_calibration(c);
	}
	std::set<std::pair<std::int32_t, std::int32_t>> listed;
	unsigned long long seen = 0;
	while (std::getline(in, line)) {
		no++;
		if (in.eof()) {
			// write_magmap ends every line with a newline: a last line without one was cut
			// short, and its last field may have lost digits that still parse
			throw InputError(path, no,
					 "no newline at the end of the line (truncated?)");
		}
		if (line.empty()) {
			continue;
		}
		split_csv(line, f);
		if (f.size() != 11) {
			throw InputError(path, no,
					 "expected 11 columns, found " + std::to_string(f.size()));
		}
		double v[9];
		for (int i = 0; i < 9; i++) {
			if (!parse_double(f[static_cast<std::size_t>(i)], v[i])) {
				throw InputError(path, no,
						 "column " + std::to_string(i + 1) +
							 ": not a number");
			}
		}
		// Cell indices are integers in the grid's 32-bit coordinates (converting anything else
		// to int32 would be undefined or silently move the cell).
		for (int i = 0; i < 2; i++) {
			if (!(v[i] == std::floor(v[i]) && v[i] >= -2147483648.0 &&
			      v[i] <= 2147483647.0)) {
				throw InputError(path, no,
						 "column " + std::to_string(i + 1) +
							 ": not a cell index");
			}
		}
		const auto ix = static_cast<std::int32_t>(v[0]),
			   iy = static_cast<std::int32_t>(v[1]);
		if (!listed.emplace(ix, iy).second) {
			// put() would replace the cell but add it to the coarse levels twice
			throw InputError(path, no,
					 "cell " + std::to_string(ix) + "," + std::to_string(iy) +
						 " listed twice");
		}
		unsigned long long sec = 0, ses = 0;
		if (!parse_uint(f[9], sec) || sec > 255 || !parse_uint(f[10], ses)) {
			throw InputError(path, no, "sectors/sessions: not counts");
		}
		MagCell c;
		c.n = v[2], c.c = v[3], c.s = v[4], c.mag = v[5], c.mag2 = v[6], c.inc = v[7],
		c.inc2 = v[8];
		c.sectors = static_cast<std::uint8_t>(sec);
		c.sessions = static_cast<std::uint32_t>(ses);
		map.put(ix, iy, c);
		seen++;
	}
	if (seen != cells) {
		throw InputError(path, no,
				 "header says " + std::to_string(cells) + " cells, file has " +
					 std::to_string(seen) + " (truncated?)");
	}
	map.set_version(version);
	if (beacons_out) {
		*beacons_out = std::move(beacons);
	}
	return map;
}

void write_magmap(const MagMap &map, const std::string &path, const std::vector<BeaconPos> &beacons)
{
	const std::string tmp = path + ".tmp";
	FILE *f = std::fopen(tmp.c_str(), "w");
	if (!f) {
		throw InputError(tmp, 0, "cannot create");
	}
	const auto cells = map.entries();
	std::fprintf(f, "%s %d\ncell_m %.17g\nlevels %d\nversion %llu\ncells %zu\n", kMagic,
		     beacons.empty() ? 2 : kVersion, map.params().cell_m, map.params().levels,
		     static_cast<unsigned long long>(map.version()), cells.size());
	const auto &cals = map.calibrations();
	std::fprintf(f, "calibrations %zu\n", cals.size());
	if (!cals.empty()) {
		std::fprintf(f, "%s\n", kCalibrationColumns);
	}
	for (const auto &c : cals) {
		std::fprintf(f, "calibration %.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n",
			     c.platform_bias[0], c.platform_bias[1], c.platform_bias[2],
			     c.hard_iron[0], c.hard_iron[1], c.hard_iron[2], c.observations);
	}
	if (!beacons.empty()) {
		std::fprintf(f, "beacons %zu\n", beacons.size());
		for (const auto &b : beacons) {
			std::fprintf(f, "beacon %u,%.17g,%.17g,%.17g\n",
				     static_cast<unsigned>(b.id), b.x, b.y, b.z);
		}
	}
	std::fprintf(f, "%s\n", kColumns);
	for (const auto &e : cells) {
		const MagCell &c = e.cell;
		std::fprintf(f, "%d,%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%u,%u\n", e.ix,
			     e.iy, c.n, c.c, c.s, c.mag, c.mag2, c.inc, c.inc2,
			     static_cast<unsigned>(c.sectors), c.sessions);
	}
	const bool ok = std::fflush(f) == 0 && fsync(fileno(f)) == 0;
	if (std::fclose(f) != 0 || !ok) {
		std::remove(tmp.c_str());
		throw InputError(tmp, 0, "write failed");
	}
	if (std::rename(tmp.c_str(), path.c_str()) != 0) {
		std::remove(tmp.c_str());
		throw InputError(path, 0, "cannot replace");
	}
}

} // namespace lodestone::io
