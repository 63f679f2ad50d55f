// SPDX-License-Identifier: BSD-3-Clause
//
// The web console's model of the broker (console/console.hpp): what it keeps of each topic,
// what it counts and skips, and the crowd map it sums from the gateways' segment states.
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "console/console.hpp"
#include "session/map_sync.hpp"
#include "../session/cmocka_cpp.hpp"

using namespace lodestone;
using namespace lodestone::console;

namespace
{

std::vector<std::uint8_t> bytes(const std::string &s)
{
	return {s.begin(), s.end()};
}

bool has(const std::string &s, const std::string &part)
{
	return s.find(part) != std::string::npos;
}

void test_json_valid_follows_rfc_8259(void **)
{
	for (const char *ok :
	     {"{}", "[]", "0", "-0.5e+3", "\"a\\u00e9\\n\"", " {\"a\":[1,true,null]} ",
	      "{\"x\":{\"y\":\"\xc3\xa9\"}}", "\"\xe2\x82\xac\"", "\"\xf0\x9f\x98\x80\""}) {
		if (!json_valid(ok)) {
			fail_msg("rejected %s", ok);
		}
	}
	for (const char *bad : {"",
				"{",
				"{\"a\"}",
				"{\"a\":1,}",
				"[1,]",
				"01",
				"1.",
				".5",
				"-",
				"1e",
				"tru",
				"nul",
				"{a:1}",
				"'a'",
				"\"a",
				"\"\\x\"",
				"\"\\u12g4\"",
				"\"tab\tin\"",
				"{} {}",
				"[1] x",
				"\"\xc0\xaf\"",
				"\"\xe2\x82\"",
				"\"\xff\"",
				"NaN",
				"Infinity"}) {
		if (json_valid(bad)) {
			fail_msg("accepted %s", bad);
		}
	}
	// nesting: 64 levels pass, 65 do not (a payload cannot exhaust the stack)
	const std::string deep64 = std::string(64, '[') + std::string(64, ']');
	const std::string deep65 = std::string(65, '[') + std::string(65, ']');
	assert_true(json_valid(deep64));
	assert_false(json_valid(deep65));
	assert_false(json_valid(std::string(100000, '[')));
}

void test_json_topics_keep_their_latest_payload_and_bad_ones_are_counted(void **)
{
	Model m("lodestone");
	const std::string pose = "{\"device_id\":\"p\",\"position\":{\"x\":1.5,\"y\":2,\"z\":1}}";
	assert_int_equal(m.apply("lodestone/device/p/pose", bytes(pose), 10.0), Model::Kind::json);
	assert_int_equal(m.apply("other/device/p/pose", bytes(pose), 10.0), Model::Kind::ignored);
	assert_int_equal(m.apply("lodestone/device/q/pose", bytes("{\"x\":"), 10.0),
			 Model::Kind::malformed);
	assert_string_equal(m.last_malformed().c_str(), "lodestone/device/q/pose: not JSON");
	// binary gateway-to-gateway traffic other than the map is not shown
	assert_int_equal(m.apply("lodestone/sync/content/a",
				 bytes("\x0a\x01"
				       "a"),
				 10.0),
			 Model::Kind::ignored);
	assert_int_equal(m.messages(), 4);
	assert_int_equal(m.malformed(), 1);
	assert_int_equal(m.topics(), 1);
	const std::string t = m.topics_json(12.5);
	assert_true(
		has(t, "\"lodestone/device/p/pose\":{\"payload\":" + pose + ",\"age_s\":2.500}"));
	assert_false(has(t, "device/q"));
	assert_string_equal(
		m.msg_json("lodestone/device/p/pose").c_str(),
		("{\"topic\":\"lodestone/device/p/pose\",\"payload\":" + pose + "}").c_str());
	// a newer payload replaces it; an empty one (a retained message cleared) removes it
	assert_int_equal(m.apply("lodestone/device/p/pose", bytes("{\"a\":2}"), 13.0),
			 Model::Kind::json);
	assert_true(has(m.topics_json(13.0), "{\"payload\":{\"a\":2},\"age_s\":0.000}"));
	assert_int_equal(m.apply("lodestone/device/p/pose", {}, 14.0), Model::Kind::json);
	assert_int_equal(m.topics(), 0);
	assert_string_equal(m.msg_json("lodestone/device/p/pose").c_str(),
			    "{\"topic\":\"lodestone/device/p/pose\",\"payload\":null}");
	// map/version sets the cell size the map is drawn with
	assert_true(m.cell_m() == 0.3);
	m.apply("lodestone/map/version", bytes("{\"version\":7,\"cells\":2,\"cell_m\":0.25}"), 15);
	assert_true(m.cell_m() == 0.25);
	assert_true(has(m.map_json(), "\"cell_m\":0.25,\"segments\":0,\"version\":7,"));
}

void test_a_devices_poses_leave_a_trail_a_late_page_starts_with(void **)
{
	ModelLimits lim;
	lim.max_trail = 3;
	Model m("lodestone", 0.3, lim);
	auto pose = [&](const std::string &status, double x, double y, int tus, double at) {
		const std::string j =
			"{\"device_id\":\"p\",\"time_us\":\"" + std::to_string(tus) +
			"\",\"theta\":0.5,\"position\":{" +
			(x != 0 ? "\"x\":" + std::to_string(x) + "," : std::string()) +
			"\"y\":" + std::to_string(y) + ",\"z\":1.2}" + status + "}";
		return m.apply("lodestone/device/p/pose", bytes(j), at);
	};
	// initializing (by name, or left out as proto3's default) leaves no point; tracking does,
	// an x left out (0) included; the same pose again is one point
	pose("", 5, 5, 1, 10);
	pose(",\"status\":\"POSE_INITIALIZING\"", 5, 5, 2, 10);
	assert_false(has(m.topics_json(10), "\"trail\""));
	pose(",\"status\":\"POSE_TRACKING\"", 0, 1, 3, 11);
	pose(",\"status\":\"POSE_TRACKING\"", 0, 1, 3, 11.5);
	pose(",\"status\":2", 2, 1, 4, 12);
	const std::string j = m.topics_json(13);
	assert_true(has(j, "\"trail\":[[0.000,1.000,2.000,\"3\"],[2.000,1.000,1.000,\"4\"]]"));
	assert_true(json_valid("{" + j + "}"));
	// the last max_trail points, oldest first
	for (int i = 0; i < 4; i++) {
		pose(",\"status\":\"POSE_CONVERGING\"", 3 + i, 1, 10 + i, 20 + i);
	}
	assert_true(has(m.topics_json(23),
			"\"trail\":[[4.000,1.000,2.000,\"11\"],[5.000,1.000,1.000,"
			"\"12\"],[6.000,1.000,0.000,\"13\"]]"));
	// a cleared pose takes its trail with it; other topics never have one
	m.apply("lodestone/device/p/pose", {}, 30);
	m.apply("lodestone/device/p/stats", bytes("{\"status\":2,\"position\":{\"x\":1}}"), 30);
	assert_false(has(m.topics_json(30), "\"trail\""));
}

void test_limits_bound_what_a_broker_can_make_it_keep(void **)
{
	ModelLimits lim;
	lim.max_topics = 2;
	lim.max_payload = 16;
	Model m("p", 0.3, lim);
	assert_int_equal(m.apply("p/a", bytes("1"), 0), Model::Kind::json);
	assert_int_equal(m.apply("p/b", bytes("2"), 0), Model::Kind::json);
	assert_int_equal(m.apply("p/c", bytes("3"), 0), Model::Kind::dropped);
	assert_int_equal(m.apply("p/a", bytes("4"), 0), Model::Kind::json); // known: replaced
	assert_int_equal(m.apply("p/a", bytes("\"" + std::string(20, 'x') + "\""), 0),
			 Model::Kind::malformed);
	assert_int_equal(m.topics(), 2);
	assert_int_equal(m.dropped(), 1);
	assert_string_equal(m.last_malformed().c_str(), "p/a: payload too large");
	assert_true(has(m.topics_json(0), "\"p/a\":{\"payload\":4,"));
}

std::vector<std::uint8_t> segment(const char *gw, std::uint64_t seg, std::uint64_t rev, int state,
				  std::vector<std::pair<session::CellKey, session::CellSums>> cells)
{
	session::SegmentState st;
	st.gateway = gw, st.segment = seg, st.session = 1, st.device = "phone-a";
	st.state = state, st.revision = rev, st.weight = 1;
	st.cells = std::move(cells);
	std::vector<std::uint8_t> out;
	assert_true(session::encode_contribution(st, out));
	return out;
}

session::CellSums sums(double n, double dir_rad, double r)
{
	session::CellSums c;
	c.n = n, c.c = n * r * std::cos(dir_rad), c.s = n * r * std::sin(dir_rad);
	return c;
}

void test_the_map_sums_each_segments_newest_state_over_gateways(void **)
{
	Model m("lodestone");
	const auto k = session::cell_key(-3, 7);
	// gateway 1's segment: 4 observations at 90°, gateway 2's: 4 at 0°
	assert_int_equal(m.apply("lodestone/sync/map/gw1/5",
				 segment("gw1", 5, 100, 1, {{k, sums(4, M_PI / 2, 1)}}), 0),
			 Model::Kind::map);
	assert_int_equal(m.apply("lodestone/sync/map/gw2/9",
				 segment("gw2", 9, 50, 0, {{k, sums(4, 0, 1)}}), 0),
			 Model::Kind::map);
	assert_int_equal(m.segments(), 2);
	// summed as vectors: 45°, weight 8, mean resultant length cos 45° = 0.707
	assert_true(has(m.map_json(), "\"segments\":2,") &&
		    has(m.map_json(), "[-3,7,0.7854,8,0.707]"));
	// an older state of a segment than the one held is ignored
	assert_int_equal(m.apply("lodestone/sync/map/gw1/5",
				 segment("gw1", 5, 99, 1, {{k, sums(1, M_PI, 1)}}), 0),
			 Model::Kind::ignored);
	// rolled back (state 2): its cells leave the map; gw2's alone remain
	assert_int_equal(m.apply("lodestone/sync/map/gw1/5", segment("gw1", 5, 101, 2, {}), 0),
			 Model::Kind::map);
	assert_true(has(m.map_json(), "\"segments\":1,") &&
		    has(m.map_json(), "[-3,7,0.0000,4,1.000]"));
	// not a MapContribution: counted and skipped, the map unchanged
	assert_int_equal(m.apply("lodestone/sync/map/gw3/1", bytes("\xff\xff\xff"), 0),
			 Model::Kind::malformed);
	assert_int_equal(m.segments(), 1);
	// the retained state cleared
	assert_int_equal(m.apply("lodestone/sync/map/gw2/9", {}, 0), Model::Kind::map);
	assert_true(has(m.map_json(), "\"cells\":[]}"));
}

void test_the_map_decays_each_segment_from_its_revision_as_the_gateways_do(void **)
{
	Model m("lodestone");
	m.set_half_life_days(30);
	const auto k = session::cell_key(2, 2);
	const std::uint64_t day = 86400ULL * 1000000ULL, now = 1000 * day;
	// a fresh segment at 90° and one 30 days old (one half-life) at 0°, 4 observations each
	m.apply("lodestone/sync/map/gw1/1", segment("gw1", 1, now, 1, {{k, sums(4, M_PI / 2, 1)}}),
		0);
	m.apply("lodestone/sync/map/gw2/1",
		segment("gw2", 1, now - 30 * day, 1, {{k, sums(4, 0, 1)}}), 0);
	// weights 4 and 2: atan2(4, 2) = 1.1071 rad, weight 6, R = hypot(4, 2) / 6 = 0.745
	assert_true(has(m.map_json(now), "[2,2,1.1071,6,0.745]"));
	assert_true(has(m.topics_json(0, now), "[2,2,1.1071,6,0.745]"));
	// without a clock, or with the half-life 0: the sums as published
	assert_true(has(m.map_json(), "[2,2,0.7854,8,0.707]"));
	m.set_half_life_days(0);
	assert_true(has(m.map_json(now), "[2,2,0.7854,8,0.707]"));
	// a revision ahead of the console's clock is not grown
	m.set_half_life_days(30);
	assert_true(has(m.map_json(now - 30 * day), "[2,2,0.7854,8,0.707]"));
	// the gateways' own half-life, as map/version says it: at 15 days the old segment is two
	// half-lives old, weights 4 and 1: atan2(4, 1) = 1.3258 rad, R = hypot(4, 1) / 5 = 0.825
	const auto version = [](const char *h) {
		const std::string p = std::string("{\"version\":3,\"cells\":1,\"total_weight\":8,"
						  "\"gateway\":\"gw1\",\"cell_m\":0.3") +
				      h + "}";
		return std::vector<std::uint8_t>(p.begin(), p.end());
	};
	assert_int_equal(m.apply("lodestone/map/version", version(",\"half_life_days\":15"), 0),
			 Model::Kind::json);
	assert_true(m.half_life_days() == 15);
	assert_true(has(m.map_json(now), "[2,2,1.3258,5,0.825]"));
	// a gateway from before it said none: the half-life stays
	m.apply("lodestone/map/version", version(""), 0);
	assert_true(m.half_life_days() == 15);
	// one given on the command line is kept whatever the gateways say
	m.set_half_life_days(30, true);
	m.apply("lodestone/map/version", version(",\"half_life_days\":15"), 0);
	assert_true(m.half_life_days() == 30);
	assert_true(has(m.map_json(now), "[2,2,1.1071,6,0.745]"));
}

void test_a_snapshot_page_holds_the_state_as_json_that_cannot_end_its_element(void **)
{
	const std::string state = "{\"topics\":{\"p/x\":{\"payload\":\"</script><b>\"}}}";
	const std::string page = snapshot_page(state);
	const std::string open = "<script id=\"lodestone-snapshot\" type=\"application/json\">";
	const auto at = page.find(open);
	assert_true(at != std::string::npos);
	assert_true(at < page.find("<script>")); // before the page's script, which reads it
	const auto end = page.find("</script>", at);
	const std::string json = page.substr(at + open.size(), end - at - open.size());
	// the same JSON, "</" written "<\/" (a JSON escape of '/'), so the element ends where it
	// should
	assert_string_equal(json.c_str(),
			    "{\"topics\":{\"p/x\":{\"payload\":\"<\\/script><b>\"}}}");
	assert_true(json_valid(json));
	assert_int_equal(page.size(), std::string(kConsolePage).size() + open.size() + json.size() +
					      std::string("</script>\n").size());
}

} // namespace

int main()
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_json_valid_follows_rfc_8259),
		cmocka_unit_test(
			test_json_topics_keep_their_latest_payload_and_bad_ones_are_counted),
		cmocka_unit_test(test_a_devices_poses_leave_a_trail_a_late_page_starts_with),
		cmocka_unit_test(test_limits_bound_what_a_broker_can_make_it_keep),
		cmocka_unit_test(test_the_map_sums_each_segments_newest_state_over_gateways),
		cmocka_unit_test(
			test_the_map_decays_each_segment_from_its_revision_as_the_gateways_do),
		cmocka_unit_test(
			test_a_snapshot_page_holds_the_state_as_json_that_cannot_end_its_element),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
