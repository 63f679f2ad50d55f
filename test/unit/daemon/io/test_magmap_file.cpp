// SPDX-License-Identifier: BSD-3-Clause
// The magnetic map's file format (io/magmap_file): a map reads back exactly, every kind of
// damage is an InputError naming file and line, and a failed write leaves the old map in place.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <string>
#include <unistd.h>
#include <vector>

#include "io/error.hpp"
#include "io/magmap_file.hpp"
#include "temp_dir.hpp"

// last: CMocka defines fail() and friends as macros
#include "../../cmocka.hpp"

using namespace lodestone;
using lodestone::test::read_text;
using lodestone::test::TempDir;
using lodestone::test::write_text;

namespace
{

/// A map with awkward content: negative cells, fractional and tiny weights, every sector
/// pattern, several sessions, values that need all 17 digits.
MagMap sample_map(const MagMap::Params &p = {})
{
	MagMap m(p);
	for (int i = 0; i < 400; i++) {
		MagObservation o;
		o.x = -3.1 + 0.0173 * i;
		o.y = 2.2 - 0.0231 * i;
		o.dir_rad = std::remainder(0.1 * i, 2 * M_PI);
		o.magnitude_ut = 40 + std::sin(0.3 * i) * 7.123456789;
		o.inclination_rad = 1.0 + 0.01 * std::cos(0.7 * i);
		o.device_yaw_rad = 0.9 * i;
		o.session = 1 + static_cast<std::uint32_t>(i / 150);
		o.weight = (i % 7 == 0) ? 1.0 / 3.0 : 1.0;
		m.add(o);
	}
	m.set_version(987654321012ull);
	DeviceCalibration c;
	c.platform_bias[0] = -53.0312345678901, c.platform_bias[1] = 26.5,
	c.platform_bias[2] = -1e-3;
	c.hard_iron[0] = 1.7, c.hard_iron[1] = -0.8123456789012345, c.hard_iron[2] = 0;
	c.observations = 1234;
	m.add_calibration(c);
	c.platform_bias[0] = 1.14, c.hard_iron[2] = -0.4, c.observations = 7;
	m.add_calibration(c);
	return m;
}

void expect_same_cells(const MagMap &a, const MagMap &b)
{
	const auto ea = a.entries(), eb = b.entries();
	assert_int_equal(ea.size(), eb.size());
	for (std::size_t i = 0; i < ea.size(); i++) {
		assert_int_equal(ea[i].ix, eb[i].ix);
		assert_int_equal(ea[i].iy, eb[i].iy);
		const MagCell &x = ea[i].cell, &y = eb[i].cell;
		// bit for bit: 17 significant digits are enough for any double
		assert_true(x.n == y.n && x.c == y.c && x.s == y.s);
		assert_true(x.mag == y.mag && x.mag2 == y.mag2);
		assert_true(x.inc == y.inc && x.inc2 == y.inc2);
		assert_int_equal(x.sectors, y.sectors);
		assert_int_equal(x.sessions, y.sessions);
	}
	assert_int_equal(a.calibrations().size(), b.calibrations().size());
	for (std::size_t i = 0; i < a.calibrations().size(); i++) {
		const DeviceCalibration &x = a.calibrations()[i], &y = b.calibrations()[i];
		for (int k = 0; k < 3; k++) {
			assert_true(x.platform_bias[k] == y.platform_bias[k]);
			assert_true(x.hard_iron[k] == y.hard_iron[k]);
		}
		assert_true(x.observations == y.observations);
	}
}

/// read_magmap(path) must throw an InputError naming @p path and @p line, whose message
/// contains @p what.
void expect_read_error(const std::string &path, std::size_t line, const char *what)
{
	try {
		(void)io::read_magmap(path);
	} catch (const io::InputError &e) {
		const std::string msg = e.what();
		const std::string where = path + (line ? ":" + std::to_string(line) : "") + ": ";
		if (e.file() != path || e.line() != line || msg.rfind(where, 0) != 0 ||
		    msg.find(what) == std::string::npos) {
			fail_msg("expected '%s...%s', got '%s' (line %zu)", where.c_str(), what,
				 msg.c_str(), e.line());
		}
		return;
	}
	fail_msg("%s: read without an error, expected line %zu: %s", path.c_str(), line, what);
}

/// A valid file of one device calibration (line 8) and 3 cells (lines 10-12) as text, to damage.
std::string valid_text(const TempDir &d)
{
	MagMap m;
	DeviceCalibration c;
	c.platform_bias[0] = -53, c.hard_iron[0] = 1.7;
	c.observations = 100;
	m.add_calibration(c);
	for (int k = 0; k < 3; k++) {
		MagObservation o;
		o.x = 0.3 * k + 0.1, o.y = 0.1, o.dir_rad = 0.5, o.magnitude_ut = 45;
		m.add(o);
	}
	io::write_magmap(m, d / "valid.map");
	return read_text(d / "valid.map");
}

std::vector<std::string> lines_of(const std::string &text)
{
	std::vector<std::string> v;
	std::size_t s = 0;
	for (std::size_t i = 0; i < text.size(); i++) {
		if (text[i] == '\n') {
			v.push_back(text.substr(s, i - s));
			s = i + 1;
		}
	}
	return v;
}

std::string join(const std::vector<std::string> &v)
{
	std::string s;
	for (const auto &l : v) {
		s += l + "\n";
	}
	return s;
}

/// @p text with line @p no (1-based) replaced by @p repl.
std::string with_line(const std::string &text, std::size_t no, const std::string &repl)
{
	auto v = lines_of(text);
	v[no - 1] = repl;
	return join(v);
}

/// Field @p col (0-based) of cell line @p no replaced by @p value.
std::string with_field(const std::string &text, std::size_t no, std::size_t col,
		       const std::string &value)
{
	const std::string l = lines_of(text)[no - 1];
	std::vector<std::string> f;
	std::size_t s = 0;
	for (std::size_t i = 0; i <= l.size(); i++) {
		if (i == l.size() || l[i] == ',') {
			f.push_back(l.substr(s, i - s));
			s = i + 1;
		}
	}
	f[col] = value;
	std::string r;
	for (std::size_t i = 0; i < f.size(); i++) {
		r += (i ? "," : "") + f[i];
	}
	return with_line(text, no, r);
}

} // namespace

static void test_a_written_map_reads_back_bit_for_bit(void **)
{
	TempDir d;
	for (const MagMap::Params &p : {MagMap::Params{}, MagMap::Params{0.25, 3}}) {
		const MagMap m = sample_map(p);
		const std::string path = d / "map.csv";
		io::write_magmap(m, path);
		const MagMap r = io::read_magmap(path);
		assert_true(r.params().cell_m == p.cell_m);
		assert_int_equal(r.params().levels, p.levels);
		assert_true(r.version() == m.version());
		expect_same_cells(m, r);
		expect_near(r.total_weight(), m.total_weight(), 1e-9);
		// the coarse levels are rebuilt from the finest one: every lookup, fall-backs
		// included, answers as the original map does
		for (int ix = 0; - 4 + ix * 0.11 < 4; ix++) {
			const double x = -4 + ix * 0.11;
			for (int iy = 0; - 8 + iy * 0.13 < 3; iy++) {
				const double y = -8 + iy * 0.13;
				const MagLookup a = m.lookup(x, y), b = r.lookup(x, y);
				assert_true(a.ok == b.ok);
				if (a.ok) {
					assert_int_equal(a.level, b.level);
					expect_near(
						std::remainder(a.mean_rad - b.mean_rad, 2 * M_PI),
						0, 1e-12);
					expect_near(a.sigma_rad, b.sigma_rad, 1e-12);
					expect_near(a.confidence, b.confidence, 1e-12);
				}
			}
		}
		// the format is a fixed point: writing what was read gives the same bytes
		io::write_magmap(r, d / "again.csv");
		assert_true(read_text(path) == read_text(d / "again.csv"));
		// and the write left no temporary file behind
		assert_false(std::filesystem::exists(path + ".tmp"));
	}
	// an empty map is a valid map
	io::write_magmap(MagMap{}, d / "empty.csv");
	assert_int_equal(io::read_magmap(d / "empty.csv").cells(), 0);
}

static void test_a_version_1_map_still_reads(void **)
{
	// version 1 had no device calibrations: the same header without lines 6-8
	TempDir d;
	const auto v2 = lines_of(valid_text(d));
	std::vector<std::string> v1(v2.begin(), v2.begin() + 5);
	v1[0] = "lodestone-magmap 1";
	v1.insert(v1.end(), v2.begin() + 8, v2.end());
	write_text(d / "v1.map", join(v1));
	const MagMap r = io::read_magmap(d / "v1.map");
	assert_int_equal(r.cells(), 3);
	assert_true(r.calibrations().empty());
	// and a version 2 map without calibrations has no calibration column line
	io::write_magmap(MagMap{}, d / "none.map");
	const auto none = lines_of(read_text(d / "none.map"));
	assert_true(none[5] == "calibrations 0");
	assert_true(none[6].rfind("ix,iy,", 0) == 0);
}

static void test_a_map_carries_the_beacon_frame_it_was_built_in(void **)
{
	TempDir d;
	const MagMap m = sample_map(MagMap::Params{});
	// digits a float would lose, and an id past 2^31
	const std::vector<BeaconPos> b = {{0, 1.607, 9.771, 2.559},
					  {4000000000u, -7.883000000000001, 3.257, 2.568}};
	const std::string path = d / "framed.map";
	io::write_magmap(m, path, b);
	const auto lines = lines_of(read_text(path));
	assert_true(lines[0] == "lodestone-magmap 3");
	std::vector<BeaconPos> r;
	const MagMap back = io::read_magmap(path, &r);
	expect_same_cells(m, back);
	assert_int_equal(r.size(), 2);
	for (std::size_t i = 0; i < 2; i++) {
		assert_int_equal(r[i].id, b[i].id);
		assert_true(r[i].x == b[i].x && r[i].y == b[i].y && r[i].z == b[i].z);
	}
	// without a frame it is a version 2 file, as before; reading one gives no beacons
	io::write_magmap(m, d / "plain.map");
	assert_true(lines_of(read_text(d / "plain.map"))[0] == "lodestone-magmap 2");
	r = b;
	(void)io::read_magmap(d / "plain.map", &r);
	assert_true(r.empty());
	// a damaged beacon line is an error naming its line
	std::size_t at = 0;
	while (lines[at].rfind("beacons ", 0) != 0) {
		at++;
	}
	const std::string ok = read_text(path), p = d / "bad.map";
	struct Case {
		std::size_t line;
		std::string repl;
		const char *what;
	};
	const Case cases[] = {
		{at + 1, "beacons two", "beacons: expected a count"},
		{at + 1, "beacon 2", "expected 'beacons ...'"},
		{at + 2, "beacon 0,1.6,9.7", "beacon: expected id,x,y,z, found 3 columns"},
		{at + 2, "beacon x,1.6,9.7,2.5", "beacon: id is not a 32-bit count"},
		{at + 2, "beacon 4294967296,1.6,9.7,2.5", "beacon: id is not a 32-bit count"},
		{at + 2, "beacon 0,1.6,nan,2.5", "beacon column 3: not a number"},
		{at + 3, "ix,iy,n,c,s,mag,mag2,inc,inc2,sectors,sessions", "expected 'beacon ...'"},
	};
	for (const Case &c : cases) {
		write_text(p, with_line(ok, c.line, c.repl));
		expect_read_error(p, c.line, c.what);
	}
}

static void test_a_missing_file_is_an_error_naming_it(void **)
{
	TempDir d;
	expect_read_error(d / "nope.csv", 0, "cannot open");
}

static void test_damaged_headers_are_errors_naming_file_and_line(void **)
{
	TempDir d;
	const std::string ok = valid_text(d);
	const std::string p = d / "bad.csv";
	struct Case {
		std::size_t line;
		std::string repl;
		const char *what;
	};
	const Case cases[] = {
		{1, "lodestone-map 1", "expected 'lodestone-magmap ...'"},
		{1, "lodestone-magmap", "expected 'lodestone-magmap ...'"},
		{1, "lodestone-magmap 4", "version 4 is not supported"},
		{1, "lodestone-magmap 0", "version 0 is not supported"},
		{1, "lodestone-magmap 1.0", "version 1.0 is not supported"},
		{2, "cell_m abc", "cell_m: not a positive number"},
		{2, "cell_m -0.3", "cell_m: not a positive number"},
		{2, "cell_m 0", "cell_m: not a positive number"},
		{2, "cell_m nan", "cell_m: not a positive number"},
		{2, "cell 0.3", "expected 'cell_m ...'"},
		{3, "levels 0", "levels: expected 1..12"},
		{3, "levels 13", "levels: expected 1..12"},
		{3, "levels -1", "levels: expected 1..12"},
		{4, "version 1x", "version: not a number"},
		{5, "cells three", "cells: not a number"},
		{6, "calibrations one", "calibrations: expected a count"},
		{6, "calibrations -1", "calibrations: expected a count"},
		{6, "calibration 1", "expected 'calibrations ...'"},
		{7, "platform_bias_x,hard_iron_x", "expected the calibration column line"},
		{8, "calib -53,0,0,1.7,0,0,100", "expected 'calibration ...'"},
		{8, "calibration -53,0,0,1.7,0,0", "calibration: expected 7 columns, found 6"},
		{8, "calibration -53,0,0,1.7,0,0,100,1", "calibration: expected 7 columns"},
		{8, "calibration -53,0,x,1.7,0,0,100", "calibration column 3: not a number"},
		{8, "calibration -53,0,0,inf,0,0,100", "calibration column 4: not a number"},
		{8, "calibration -53,0,0,1.7,0,0,nan", "calibration column 7: not a number"},
		{9, "ix,iy,n,c,s,mag,mag2,inc,inc2,sectors", "expected the column line"},
	};
	for (const Case &c : cases) {
		write_text(p, with_line(ok, c.line, c.repl));
		expect_read_error(p, c.line, c.what);
	}
	write_text(p, "");
	expect_read_error(p, 1, "missing 'lodestone-magmap' line");
}

static void test_garbage_in_a_cell_line_is_an_error_naming_file_and_line(void **)
{
	TempDir d;
	const std::string ok = valid_text(d);
	const std::string p = d / "bad.csv";
	// every numeric column of the second cell (line 11), with text, two dots, an empty field,
	// a non-finite or an overflowing value
	for (std::size_t col = 0; col < 9; col++) {
		for (const char *junk : {"abc", "1.2.3", "", "nan", "inf", "1e999", "4,"}) {
			write_text(p, with_field(ok, 11, col, junk));
			expect_read_error(p, 11,
					  std::strchr(junk, ',') ? "expected 11 columns"
								 : "not a number");
		}
	}
	// a cell index must be an integer that fits the grid's 32-bit coordinates
	for (const char *idx : {"1.5", "-0.25", "1e12", "-3000000000"}) {
		for (std::size_t col : {0, 1}) {
			write_text(p, with_field(ok, 11, col, idx));
			expect_read_error(p, 11, "not a cell index");
		}
	}
	// counts: sectors is an 8-bit mask, sessions a count
	for (const char *v : {"256", "-1", "x", "1.5"}) {
		write_text(p, with_field(ok, 11, 9, v));
		expect_read_error(p, 11, "sectors/sessions: not counts");
	}
	for (const char *v : {"-1", "x", "1.5"}) {
		write_text(p, with_field(ok, 11, 10, v));
		expect_read_error(p, 11, "sectors/sessions: not counts");
	}
	// too few and too many columns
	write_text(p, with_line(ok, 11, "1,2,3"));
	expect_read_error(p, 11, "expected 11 columns, found 3");
	write_text(p, with_line(ok, 11, lines_of(ok)[10] + ",0"));
	expect_read_error(p, 11, "expected 11 columns, found 12");
	// the same cell twice (the coarse levels would count it twice)
	write_text(p, with_line(ok, 12, lines_of(ok)[9]));
	expect_read_error(p, 12, "listed twice");
}

static void test_every_truncation_of_a_map_file_is_an_error(void **)
{
	TempDir d;
	const std::string ok = valid_text(d);
	const std::string p = d / "cut.csv";
	const auto lines = lines_of(ok);
	assert_int_equal(lines.size(), 12);
	// cut after every byte: never a crash, never a map that silently lacks a cell or the
	// digits of the last field
	for (std::size_t n = 0; n < ok.size(); n++) {
		write_text(p, ok.substr(0, n));
		try {
			(void)io::read_magmap(p);
			fail_msg("a file cut to %zu of %zu bytes was read without an error", n,
				 ok.size());
		} catch (const io::InputError &e) {
			assert_true(e.file() == p);
			assert_true(e.line() >= 1 && e.line() <= lines.size());
		}
	}
	// the header promises 3 cells: missing whole lines say so
	write_text(p, join({lines.begin(), lines.end() - 1}));
	expect_read_error(p, 11, "header says 3 cells, file has 2");
	// and an extra cell line is as wrong as a missing one
	std::vector<std::string> more(lines);
	more.push_back("40,40," +
		       lines[11].substr(lines[11].find(',', lines[11].find(',') + 1) + 1));
	write_text(p, join(more));
	expect_read_error(p, 13, "header says 3 cells, file has 4");
}

static void test_a_failed_write_leaves_the_old_map_in_place(void **)
{
	TempDir d;
	const std::string path = d / "map.csv";
	const MagMap old_map = sample_map();
	io::write_magmap(old_map, path);
	const std::string old_bytes = read_text(path);
	MagMap new_map;
	MagObservation o;
	o.x = 9, o.y = 9;
	new_map.add(o);

	// 1. the temporary file cannot be created (a folder is in its way)
	std::filesystem::create_directory(path + ".tmp");
	try {
		io::write_magmap(new_map, path);
		fail_msg("write_magmap succeeded though %s.tmp is a folder", path.c_str());
	} catch (const io::InputError &e) {
		assert_true(e.file() == path + ".tmp");
	}
	assert_true(read_text(path) == old_bytes);
	std::filesystem::remove(path + ".tmp");

	// 2. the disk fills up while writing: the temporary file is /dev/full
	if (std::filesystem::exists("/dev/full")) {
		std::filesystem::create_symlink("/dev/full", path + ".tmp");
		try {
			io::write_magmap(new_map, path);
			fail_msg("write_magmap succeeded on a full disk");
		} catch (const io::InputError &e) {
			assert_true(e.file() == path + ".tmp");
			assert_non_null(std::strstr(e.what(), "write failed"));
		}
		assert_true(read_text(path) == old_bytes);
		// the temporary is cleaned up
		assert_false(
			std::filesystem::exists(std::filesystem::symlink_status(path + ".tmp")));
	}
	expect_same_cells(io::read_magmap(path), old_map);

	// 3. the folder does not exist
	try {
		io::write_magmap(new_map, d / "no/such/folder/map.csv");
		fail_msg("write_magmap succeeded into a missing folder");
	} catch (const io::InputError &e) {
		assert_true(e.file() == d / "no/such/folder/map.csv.tmp");
	}

	// and a successful write replaces the map
	io::write_magmap(new_map, path);
	expect_same_cells(io::read_magmap(path), new_map);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_a_written_map_reads_back_bit_for_bit),
		cmocka_unit_test(test_a_version_1_map_still_reads),
		cmocka_unit_test(test_a_map_carries_the_beacon_frame_it_was_built_in),
		cmocka_unit_test(test_a_missing_file_is_an_error_naming_it),
		cmocka_unit_test(test_damaged_headers_are_errors_naming_file_and_line),
		cmocka_unit_test(test_garbage_in_a_cell_line_is_an_error_naming_file_and_line),
		cmocka_unit_test(test_every_truncation_of_a_map_file_is_an_error),
		cmocka_unit_test(test_a_failed_write_leaves_the_old_map_in_place),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
