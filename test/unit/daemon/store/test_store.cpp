// SPDX-License-Identifier: BSD-3-Clause
//
// The SQLite store: devices and tokens (digests only), the map's rows and cells through a
// delta and back, snapshots, recordings, and the errors a wrong file gives.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <sqlite3.h>
#include <string>
#include <unistd.h>

#include "store/store.hpp"
#include "../session/cmocka_cpp.hpp"

using namespace lodestone;
using namespace lodestone::store;

namespace
{

std::string temp_path()
{
	char dir[] = "/tmp/lodestone-store-XXXXXX";
	assert_non_null(mkdtemp(dir));
	return std::string(dir) + "/s.db";
}

// Whether @p f throws a StoreError.
template <class F> bool throws_store_error(F f)
{
	try {
		f();
	} catch (const StoreError &) {
		return true;
	}
	return false;
}

void test_tokens_authenticate_their_device_and_are_stored_as_digests(void **)
{
	const std::string p = temp_path();
	Store s(p, Store::Mode::create);
	const std::string t = s.add_device("phone-1", session::Role::phone);
	assert_int_equal(t.size(), 64);
	const auto d = s.device_by_token(t);
	assert_true(d.has_value());
	assert_string_equal(d->id.c_str(), "phone-1");
	assert_false(s.device_by_token(std::string(64, '0')).has_value());
	// the token itself is nowhere in the file's devices table
	sqlite3_stmt *q = nullptr;
	sqlite3_prepare_v2(s.db(), "SELECT COUNT(*) FROM devices WHERE token_sha256 = ?", -1, &q,
			   nullptr);
	sqlite3_bind_text(q, 1, t.c_str(), -1, SQLITE_TRANSIENT);
	assert_int_equal(sqlite3_step(q), SQLITE_ROW);
	assert_int_equal(sqlite3_column_int(q, 0), 0);
	sqlite3_finalize(q);
	assert_string_equal(token_digest("abc").c_str(),
			    "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
	// ids: taken, invalid
	assert_true(
		throws_store_error([&] { (void)s.add_device("phone-1", session::Role::phone); }));
	assert_false(valid_device_id("has space"));
	assert_false(valid_device_id("a:b"));
	assert_false(valid_device_id(std::string(25, 'a')));
	// revoked tokens still resolve (so the daemon can say why) but carry the time
	assert_true(s.revoke_device("phone-1", 123));
	assert_int_equal(s.device_by_token(t)->revoked_us, 123);
	assert_false(s.revoke_device("phone-1", 124));
}

void test_the_map_goes_through_a_delta_and_loads_back(void **)
{
	const std::string p = temp_path();
	session::CrowdMap m;
	for (std::uint64_t sess = 1; sess <= 2; sess++) {
		session::ChunkBuilder b(0.3);
		for (int k = 0; k < 40; k++) {
			MagObservation o;
			o.x = 0.1 * k;
			o.y = 1.0;
			o.dir_rad = 0.4;
			o.magnitude_ut = 40;
			o.device_yaw_rad = k;
			b.add(o, 0.02 * k);
		}
		session::MapChunk c;
		c.session = sess;
		c.device = sess == 1 ? "a" : "b";
		c.seq = 1;
		c.cells = b.take();
		(void)m.add_chunk(c, 5);
	}
	{
		Store s(p, Store::Mode::create);
		(void)s.add_device("a", session::Role::phone);
		s.begin();
		s.apply_map_delta(m.take_delta(), 7, m.cells(), m.total_weight(), 99);
		s.put_map_snapshot(7, m.snapshot());
		s.commit();
		assert_string_equal(s.integrity_check().c_str(), "ok");
	}
	Store s(p, Store::Mode::existing);
	session::CrowdMap back;
	assert_int_equal(s.load_map(back), 7);
	assert_int_equal(back.cells(), m.cells());
	assert_true(std::fabs(back.total_weight() - m.total_weight()) < 1e-9);
	const auto snap = s.map_snapshot(7);
	assert_true(snap.has_value());
	assert_int_equal(snap->cells(), m.snapshot().cells());
	assert_int_equal(snap->version(), 0); // the snapshot blob keeps the MagMap's own counter
	assert_false(s.map_snapshot(8).has_value());
	// and the blob decoder refuses damage
	assert_true(throws_store_error([&] { (void)decode_map({'L', 'S', 'M', '1', 1, 2}); }));
}

void test_another_gateways_segments_load_back_as_theirs(void **)
{
	const std::string p = temp_path();
	session::SegmentState st;
	st.gateway = "gw1";
	st.segment = 42;
	st.session = 7;
	st.device = "phone-1";
	st.state = 1;
	st.revision = 1000;
	st.weight = 0.5;
	session::CellSums c;
	c.n = 5;
	c.c = 4;
	c.s = 3;
	c.sector[2] = 5;
	st.cells = {{session::cell_key(1, 2), c}, {session::cell_key(3, -4), c}};
	session::CrowdMap m;
	assert_int_equal(m.put_remote(st, 1.0, 5), session::CrowdMap::remote_applied);
	{
		Store s(p, Store::Mode::create);
		s.begin();
		s.apply_map_delta(m.take_delta(), 1, m.cells(), m.total_weight(), 99);
		s.commit();
	}
	Store s(p, Store::Mode::existing);
	session::CrowdMap back;
	(void)s.load_map(back);
	assert_int_equal(back.cells(), 2);
	assert_true(back.own_segments().empty()); // not this gateway's
	// the same state again (a retained copy after a restart) is not newer
	assert_int_equal(back.put_remote(st, 1.0, 6), session::CrowdMap::remote_stale);
	st.state = 2;
	st.cells.clear();
	st.revision = 2000;
	assert_int_equal(back.put_remote(st, 1.0, 7), session::CrowdMap::remote_applied);
	assert_int_equal(back.cells(), 0);
}

void test_a_version_1_store_is_migrated(void **)
{
	const std::string p = temp_path();
	{
		Store s(p, Store::Mode::create);
		assert_int_equal(
			sqlite3_exec(s.db(), "DROP TABLE map_remote", nullptr, nullptr, nullptr),
			SQLITE_OK);
		s.set_meta("schema_version", "1");
	}
	bool threw = false;
	try {
		Store s(p, Store::Mode::existing);
	} catch (const StoreError &) {
		threw = true; // only a writer that creates migrates
	}
	assert_true(threw);
	{
		Store s(p, Store::Mode::create);
		assert_string_equal(s.meta("schema_version")->c_str(), "5");
	}
	Store s(p, Store::Mode::existing);
	session::CrowdMap m;
	(void)s.load_map(m);                          // reads map_remote
	assert_true(s.device_calibrations().empty()); // and device_calibrations is there
}

void test_a_version_2_store_gains_device_calibrations(void **)
{
	const std::string p = temp_path();
	{
		Store s(p, Store::Mode::create);
		assert_int_equal(sqlite3_exec(s.db(), "DROP TABLE device_calibrations", nullptr,
					      nullptr, nullptr),
				 SQLITE_OK);
		s.set_meta("schema_version", "2");
	}
	{
		Store s(p, Store::Mode::create);
		assert_string_equal(s.meta("schema_version")->c_str(), "5");
	}
	Store s(p, Store::Mode::existing);
	DeviceCalibration c;
	c.platform_bias[0] = 30, c.hard_iron[2] = -1.5, c.observations = 400;
	s.put_device_calibrations("phone-1", {c}, 5);
	assert_int_equal(s.device_calibrations().size(), 1);
}

void test_a_version_3_store_gains_remote_calibrations(void **)
{
	const std::string p = temp_path();
	DeviceCalibration c;
	c.platform_bias[0] = 30, c.hard_iron[2] = -1.5, c.observations = 400;
	{
		Store s(p, Store::Mode::create);
		s.put_device_calibrations("phone-1", {c}, 5);
		assert_int_equal(sqlite3_exec(s.db(), "DROP TABLE remote_calibrations", nullptr,
					      nullptr, nullptr),
				 SQLITE_OK);
		s.set_meta("schema_version", "3");
	}
	{
		Store s(p, Store::Mode::create);
		assert_string_equal(s.meta("schema_version")->c_str(), "5");
	}
	Store s(p, Store::Mode::existing);
	assert_int_equal(s.device_calibrations().size(), 1); // what version 3 had stays
	assert_true(s.remote_calibrations().empty());
}

void test_a_version_4_store_gains_calibration_times(void **)
{
	const std::string p = temp_path();
	DeviceCalibration c;
	c.platform_bias[0] = 30, c.hard_iron[2] = -1.5, c.observations = 400;
	c.since_us = 99; // not kept by version 4
	{
		Store s(p, Store::Mode::create);
		s.put_device_calibrations("phone-1", {c}, 5);
		s.put_remote_calibrations("gw1", "phone-1", 7, {c}, 5);
		for (const char *t : {"device_calibrations", "remote_calibrations"}) {
			const std::string q =
				std::string("ALTER TABLE ") + t + " DROP COLUMN since_us";
			assert_int_equal(sqlite3_exec(s.db(), q.c_str(), nullptr, nullptr, nullptr),
					 SQLITE_OK);
		}
		s.set_meta("schema_version", "4");
	}
	{
		Store s(p, Store::Mode::create);
		assert_string_equal(s.meta("schema_version")->c_str(), "5");
	}
	Store s(p, Store::Mode::existing);
	// the rows stay, their time not known
	const auto own = s.device_calibrations();
	assert_int_equal(own.size(), 1);
	assert_true(own[0].hard_iron[2] == -1.5 && own[0].since_us == 0);
	const auto rem = s.remote_calibrations();
	assert_int_equal(rem.size(), 1);
	assert_true(rem[0].revision == 7 && rem[0].c.since_us == 0);
	// and a time is kept from now on
	s.put_device_calibrations("phone-1", {c}, 6);
	assert_true(s.device_calibrations()[0].since_us == 99);
}

void test_remote_calibrations_are_replaced_per_origin_and_device(void **)
{
	const std::string p = temp_path();
	Store s(p, Store::Mode::create);
	DeviceCalibration a, b;
	a.platform_bias[0] = 10, a.hard_iron[0] = 1.25, a.observations = 100;
	a.since_us = 1766500000123456;
	b.platform_bias[1] = -20, b.hard_iron[1] = -2.5, b.observations = 200;
	s.put_remote_calibrations("gw1", "p", 7, {a, b}, 1);
	s.put_remote_calibrations("gw2", "p", 3, {b}, 1);
	s.put_device_calibrations("p", {a}, 1); // own ones are a table of their own
	auto v = s.remote_calibrations();
	assert_int_equal(v.size(), 3);
	assert_string_equal(v[0].origin.c_str(), "gw1");
	assert_string_equal(v[0].c.device.c_str(), "p");
	assert_int_equal(v[0].revision, 7);
	assert_true(v[0].c.hard_iron[0] == 1.25 && v[0].c.observations == 100);
	assert_true(v[0].c.since_us == a.since_us && v[1].c.since_us == 0);
	assert_true(v[1].c.hard_iron[1] == -2.5 && v[1].c.platform_bias[1] == -20);
	assert_string_equal(v[2].origin.c_str(), "gw2");
	s.put_remote_calibrations("gw1", "p", 9, {}, 2); // gw1 says p has none now
	v = s.remote_calibrations();
	assert_int_equal(v.size(), 1);
	assert_string_equal(v[0].origin.c_str(), "gw2");
	assert_int_equal(s.device_calibrations().size(), 1);
}

void test_device_calibrations_are_replaced_per_device(void **)
{
	const std::string p = temp_path();
	Store s(p, Store::Mode::create);
	DeviceCalibration a, b, c;
	a.platform_bias[0] = 10, a.hard_iron[0] = 1.25, a.observations = 100;
	b.platform_bias[1] = -20, b.hard_iron[1] = -2.5, b.observations = 200;
	c.platform_bias[2] = 40, c.hard_iron[2] = 0.75, c.observations = 300;
	s.put_device_calibrations("p:2", {a, b}, 1);
	s.put_device_calibrations("q", {c}, 1);
	auto v = s.device_calibrations();
	assert_int_equal(v.size(), 3);
	assert_string_equal(v[0].device.c_str(), "p:2");
	assert_true(v[0].hard_iron[0] == 1.25 && v[0].platform_bias[0] == 10);
	assert_true(v[1].hard_iron[1] == -2.5 && v[1].observations == 200);
	assert_string_equal(v[2].device.c_str(), "q");
	s.put_device_calibrations("p:2", {c}, 2); // replaces both of p:2's
	v = s.device_calibrations();
	assert_int_equal(v.size(), 2);
	assert_true(v[0].device == "p:2" && v[0].hard_iron[2] == 0.75);
	s.put_device_calibrations("q", {}, 3);
	assert_int_equal(s.device_calibrations().size(), 1);
}

void test_a_snapshot_keeps_the_maps_device_calibrations(void **)
{
	MagMap m;
	MagObservation o;
	o.x = 1, o.y = 2, o.dir_rad = 0.5, o.magnitude_ut = 45, o.session = 1;
	for (int i = 0; i < 5; i++) {
		m.add(o);
	}
	DeviceCalibration c;
	c.platform_bias[0] = 12.5, c.platform_bias[1] = -3, c.platform_bias[2] = 7;
	c.hard_iron[0] = 1.5, c.hard_iron[1] = -0.25, c.hard_iron[2] = 2, c.observations = 321;
	c.device = "phone-a:2";
	m.add_calibration(c);
	DeviceCalibration u = c; // fitted for no device in particular (map build)
	u.device.clear();
	u.hard_iron[0] = -4;
	m.add_calibration(u);
	const auto blob = encode_map(m);
	const MagMap back = decode_map(blob);
	assert_int_equal(back.cells(), 1);
	assert_int_equal(back.calibrations().size(), 2);
	const auto &b = back.calibrations()[0];
	for (int k = 0; k < 3; k++) {
		assert_true(b.platform_bias[k] == c.platform_bias[k]);
		assert_true(b.hard_iron[k] == c.hard_iron[k]);
	}
	assert_true(b.observations == 321);
	assert_string_equal(b.device.c_str(), "phone-a:2");
	assert_true(back.calibrations()[1].device.empty() &&
		    back.calibrations()[1].hard_iron[0] == -4);
	// a snapshot of schema 3 (calibrations, no devices: 2 + 9 and 2 bytes less) reads, as
	// calibrations of no particular device
	auto v3 = blob;
	v3.resize(v3.size() - 13);
	const MagMap b3 = decode_map(v3);
	assert_int_equal(b3.calibrations().size(), 2);
	assert_true(b3.calibrations()[0].device.empty() &&
		    b3.calibrations()[0].hard_iron[0] == 1.5);
	// and one cut inside the devices is damage
	auto cutdev = blob;
	cutdev.resize(cutdev.size() - 5);
	assert_true(throws_store_error([&] { (void)decode_map(cutdev); }));
	// a snapshot from before calibrations (no trailer) still reads, without any
	MagMap plain;
	plain.add(o);
	auto old = encode_map(plain);
	old.resize(old.size() - 4); // the empty trailer's count
	assert_int_equal(decode_map(old).cells(), 1);
	assert_true(decode_map(old).calibrations().empty());
	// a cut trailer is damage
	auto cut = blob;
	cut.resize(cut.size() - 8);
	assert_true(throws_store_error([&] { (void)decode_map(cut); }));
}

void test_recordings_come_back_in_chunk_order(void **)
{
	const std::string p = temp_path();
	Store s(p, Store::Mode::create);
	s.put_session(3, "phone-1", 10, 0, true);
	s.put_recording(3, "particles=500\n", 0, 10);
	s.append_recording(3, 1, {4, 5});
	s.append_recording(3, 0, {1, 2, 3});
	const auto r = s.recording(3);
	assert_true(r.has_value());
	assert_string_equal(r->device.c_str(), "phone-1");
	assert_int_equal(r->frames.size(), 5);
	for (int i = 0; i < 5; i++) {
		assert_int_equal(r->frames[i], i + 1);
	}
	assert_false(s.recording(4).has_value());
}

void test_beacon_health_keeps_the_latest_report_per_beacon(void **)
{
	const std::string p = temp_path();
	{
		Store s(p, Store::Mode::create);
		lodestone_v1_BeaconHealth h{};
		h.id = 3;
		h.uptime_ms = 1000;
		h.attempts = 10;
		h.successes = 9;
		s.put_beacon_health(h, 100);
		h.uptime_ms = 61000;
		h.attempts = 600;
		h.successes = 590;
		h.timeouts = 7;
		h.rx_errors = 3;
		h.resets = 1;
		h.temperature_c = 41.5f;
		h.voltage_v = 3.25f;
		h.config_version = 0xABCDu;
		s.put_beacon_health(h, 200);
		h = {};
		h.id = 1;
		h.attempts = 5;
		s.put_beacon_health(h, 150);
	}
	Store s(p, Store::Mode::read_only);
	const auto v = s.beacon_health();
	assert_int_equal(v.size(), 2); // one row per beacon, ordered by id
	assert_int_equal(v[0].health.id, 1);
	assert_int_equal(v[0].updated_us, 150);
	const auto &b = v[1].health;
	assert_int_equal(b.id, 3);
	assert_int_equal(v[1].updated_us, 200); // the later report replaced the first
	assert_int_equal(b.uptime_ms, 61000);
	assert_int_equal(b.attempts, 600);
	assert_int_equal(b.successes, 590);
	assert_int_equal(b.timeouts, 7);
	assert_int_equal(b.rx_errors, 3);
	assert_int_equal(b.resets, 1);
	assert_true(b.temperature_c == 41.5f && b.voltage_v == 3.25f);
	assert_int_equal(b.config_version, 0xABCDu);
}

void test_a_file_that_is_not_a_store_is_refused_by_name(void **)
{
	const std::string p = temp_path();
	FILE *f = std::fopen(p.c_str(), "w");
	std::fputs("not sqlite at all, just text that is long enough to have a header........", f);
	std::fclose(f);
	std::string what;
	try {
		Store s(p, Store::Mode::existing);
	} catch (const StoreError &e) {
		what = e.what();
	}
	assert_true(what.find(p) != std::string::npos);
	// an existing store of another schema version
	const std::string q = temp_path();
	{
		Store s(q, Store::Mode::create);
		s.set_meta("schema_version", "99");
	}
	what.clear();
	try {
		Store s(q, Store::Mode::existing);
	} catch (const StoreError &e) {
		what = e.what();
	}
	assert_true(what.find("schema version 99 is not supported") != std::string::npos);
}

} // namespace

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_tokens_authenticate_their_device_and_are_stored_as_digests),
		cmocka_unit_test(test_the_map_goes_through_a_delta_and_loads_back),
		cmocka_unit_test(test_another_gateways_segments_load_back_as_theirs),
		cmocka_unit_test(test_a_version_1_store_is_migrated),
		cmocka_unit_test(test_a_version_2_store_gains_device_calibrations),
		cmocka_unit_test(test_a_version_4_store_gains_calibration_times),
		cmocka_unit_test(test_a_version_3_store_gains_remote_calibrations),
		cmocka_unit_test(test_remote_calibrations_are_replaced_per_origin_and_device),
		cmocka_unit_test(test_device_calibrations_are_replaced_per_device),
		cmocka_unit_test(test_a_snapshot_keeps_the_maps_device_calibrations),
		cmocka_unit_test(test_recordings_come_back_in_chunk_order),
		cmocka_unit_test(test_beacon_health_keeps_the_latest_report_per_beacon),
		cmocka_unit_test(test_a_file_that_is_not_a_store_is_refused_by_name),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
