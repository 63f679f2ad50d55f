// SPDX-License-Identifier: BSD-3-Clause
//
// SessionCore and the wire conversions: which inputs are answered with a pose, what the pose
// carries, and that the wire's quantization is exactly the documented one.
#include <cmath>
#include <cstring>

#include "session/recording.hpp"
#include "session/session_core.hpp"
#include "session/wire.hpp"
#include "sim/scenario.hpp"
#include "cmocka_cpp.hpp"

using namespace lodestone;
using namespace lodestone::session;

namespace
{

ls_envelope to_env(const sim::ScenarioEvent &e, std::uint32_t seq)
{
	ls_envelope env{};
	env.seq = seq;
	switch (e.kind) {
	case sim::ScenarioEvent::kVio:
		env.which_body = lodestone_v1_Envelope_vio_tag;
		vio_to_msg(e.vio, env.body.vio);
		break;
	case sim::ScenarioEvent::kMag:
		env.which_body = lodestone_v1_Envelope_mag_tag;
		mag_to_msg(e.mag, env.body.mag);
		break;
	case sim::ScenarioEvent::kRange:
		env.which_body = lodestone_v1_Envelope_range_tag;
		range_to_msg(e.range, e.tag_time_us, 1, env.body.range);
		break;
	}
	return env;
}

void test_times_and_ranges_round_trip_as_the_text_had_them(void **)
{
	// 6-decimal seconds (slam3d) and cm ranges come back as the same doubles
	const double t = 1520631995.994392;
	assert_true(us_to_s(s_to_us(t)) == t);
	assert_int_equal(s_to_us(t), 1520631995994392ull);
	RangeInput r{};
	r.range_m = 11.94;
	lodestone_v1_RangeReport m{};
	range_to_msg(r, 0, 1, m);
	assert_int_equal(m.range_mm, 11940);
	assert_true(range_from_msg(m, 0).range_m == 11.94);
	// absurd ranges clamp to the sint32 range (and stay absurd)
	r.range_m = 6.1e6;
	range_to_msg(r, 0, 1, m);
	assert_int_equal(m.range_mm, 2147483647);
	r.range_m = NAN;
	range_to_msg(r, 0, 1, m);
	assert_int_equal(m.range_mm, 2147483647);
	// no RangeQuality: the NLOS hint is unknown
	m.has_quality = false;
	assert_true(range_from_msg(m, 0).nlos < 0);
	assert_int_equal(s_to_us(-1), 0);
}

void test_the_platform_bias_crosses_the_wire_only_when_reported(void **)
{
	MagInput g{};
	g.t = 12.5;
	g.bx = 10.5, g.by = -20.25, g.bz = 30.125;
	lodestone_v1_MagSample m{};
	mag_to_msg(g, m);
	assert_false(m.has_platform_bias_ut);
	assert_false(mag_from_msg(m).has_platform_bias);
	// µT in floats: these values are exact in binary
	g.platform_bias[0] = -53.03125, g.platform_bias[1] = 26.5, g.platform_bias[2] = -96.9375;
	g.has_platform_bias = true;
	mag_to_msg(g, m);
	assert_true(m.has_platform_bias_ut);
	const MagInput r = mag_from_msg(m);
	assert_true(r.has_platform_bias);
	for (int k = 0; k < 3; k++) {
		assert_true(r.platform_bias[k] == g.platform_bias[k]);
	}
	assert_true(r.bx == g.bx && r.by == g.by && r.bz == g.bz);
}

void test_poses_answer_vio_and_ranges_once_initialized(void **)
{
	sim::Scenario sc("room", 3);
	EstimatorConfig cfg;
	cfg.particles = 500;
	SessionCore core(cfg, sc.beacons(), nullptr, SessionOptions{});
	std::uint32_t seq = 0;
	int vio_before = 0, vio_answered = 0, ranges_answered = 0, status_changes = 0;
	bool tracking = false;
	for (int i = 0; i < 3000; i++) {
		const auto e = sc.next();
		ls_envelope env = to_env(e, ++seq);
		lodestone_v1_PoseEstimate out{};
		const unsigned r = core.feed(env, out);
		if (r != reason_none) {
			assert_int_equal(out.input_seq, seq);
		}
		if (r & reason_status) {
			status_changes++;
		}
		if (e.kind == sim::ScenarioEvent::kVio) {
			if (!core.started()) {
				assert_int_equal(r, reason_none);
				vio_before++;
			} else {
				assert_true(r & reason_vio);
				assert_int_equal(out.time_us,
						 env.body.vio.time_us); // newest input's time
				vio_answered++;
			}
		} else if (e.kind == sim::ScenarioEvent::kRange && (r & reason_range)) {
			ranges_answered++;
		} else if (e.kind == sim::ScenarioEvent::kMag) {
			assert_int_equal(r & (reason_vio | reason_range), 0);
		}
		tracking = tracking || out.status == lodestone_v1_PoseStatus_POSE_TRACKING;
	}
	assert_true(vio_before > 0); // the first VIO samples come before any range
	assert_true(vio_answered > 900);
	assert_true(ranges_answered > 800);
	assert_true(status_changes >= 2); // initializing -> converging -> tracking
	assert_true(tracking);
	// the scenario's tag clock runs from its own origin: every range was placed
	assert_int_equal(core.counters().ranges_unaligned, 0);
	assert_true(core.estimator_counters().ranges_applied > 800);
}

void test_options_switch_the_answers_off(void **)
{
	sim::Scenario sc("room", 4);
	EstimatorConfig cfg;
	cfg.particles = 300;
	SessionOptions o;
	o.pose_every_vio = false;
	o.pose_after_range = false;
	SessionCore core(cfg, sc.beacons(), nullptr, o);
	std::uint32_t seq = 0;
	int answered = 0;
	for (int i = 0; i < 1500; i++) {
		ls_envelope env = to_env(sc.next(), ++seq);
		lodestone_v1_PoseEstimate out{};
		const unsigned r = core.feed(env, out);
		assert_int_equal(r & (reason_vio | reason_range), 0);
		answered += r != reason_none;
	}
	assert_true(answered >= 1 && answered < 20); // status changes only
}

void test_a_range_before_the_first_phone_time_is_counted_not_used(void **)
{
	sim::Scenario sc("room", 5);
	EstimatorConfig cfg;
	cfg.particles = 100;
	SessionCore core(cfg, sc.beacons(), nullptr, SessionOptions{});
	sim::ScenarioEvent e;
	do {
		e = sc.next();
	} while (e.kind != sim::ScenarioEvent::kRange);
	ls_envelope env = to_env(e, 1);
	lodestone_v1_PoseEstimate out{};
	assert_int_equal(core.feed(env, out), reason_none);
	assert_int_equal(core.counters().ranges_unaligned, 1);
	assert_int_equal(core.estimator_counters().ranges, 0);
	// other bodies are not inputs
	ls_envelope hello{};
	hello.which_body = lodestone_v1_Envelope_hello_tag;
	assert_int_equal(core.feed(hello, out), reason_none);
	assert_int_equal(core.counters().inputs, 1); // the range, not the hello
}

void test_a_recording_names_its_device_session_map_and_beacons(void **)
{
	std::vector<std::uint8_t> rec;
	ls_envelope e{};
	e.which_body = lodestone_v1_Envelope_hello_tag;
	copy_str(e.body.hello.device_id, sizeof(e.body.hello.device_id), "phone-a:2");
	assert_true(append_frame(rec, e));
	e = ls_envelope{};
	e.which_body = lodestone_v1_Envelope_welcome_tag;
	copy_str(e.body.welcome.session_id, sizeof(e.body.welcome.session_id), "s7");
	e.body.welcome.map_version = 12;
	assert_true(append_frame(rec, e));
	e = ls_envelope{};
	e.which_body = lodestone_v1_Envelope_beacon_info_tag;
	e.body.beacon_info.id = 3;
	e.body.beacon_info.has_position = true;
	e.body.beacon_info.position.x = 1.5f;
	assert_true(append_frame(rec, e));
	e = ls_envelope{};
	e.which_body = lodestone_v1_Envelope_vio_tag;
	e.body.vio.time_us = 1000;
	assert_true(append_frame(rec, e));
	int inputs = 0;
	auto info = read_recording(rec.data(), rec.size(), [&](const ls_envelope &) { inputs++; });
	assert_string_equal(info.device.c_str(), "phone-a:2");
	assert_string_equal(info.session_id.c_str(), "s7");
	assert_int_equal(info.map_version, 12);
	assert_int_equal(info.beacons.size(), 1);
	assert_true(info.beacons[0].id == 3 && info.beacons[0].x == 1.5);
	assert_int_equal(inputs, 1);
	assert_int_equal(info.bad_frames, 0);
	// a recording from before the device was recorded: no Hello, no device
	std::vector<std::uint8_t> old;
	std::size_t first = 0;
	{
		std::vector<std::uint8_t> h;
		ls_envelope x{};
		x.which_body = lodestone_v1_Envelope_hello_tag;
		copy_str(x.body.hello.device_id, sizeof(x.body.hello.device_id), "phone-a:2");
		assert_true(append_frame(h, x));
		first = h.size();
	}
	old.assign(rec.begin() + static_cast<std::ptrdiff_t>(first), rec.end());
	info = read_recording(old.data(), old.size(), [](const ls_envelope &) {});
	assert_true(info.device.empty());
	assert_string_equal(info.session_id.c_str(), "s7");
	assert_int_equal(info.bad_frames, 0);
}

} // namespace

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_times_and_ranges_round_trip_as_the_text_had_them),
		cmocka_unit_test(test_the_platform_bias_crosses_the_wire_only_when_reported),
		cmocka_unit_test(test_poses_answer_vio_and_ranges_once_initialized),
		cmocka_unit_test(test_options_switch_the_answers_off),
		cmocka_unit_test(test_a_range_before_the_first_phone_time_is_counted_not_used),
		cmocka_unit_test(test_a_recording_names_its_device_session_map_and_beacons),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
