// SPDX-License-Identifier: BSD-3-Clause
//
// lodestoned's configuration file: every key sets what it says, and every mistake names the
// file, the line and the key.
#include <cstdio>
#include <string>
#include <unistd.h>

#include "service/config.hpp"
#include "../session/cmocka_cpp.hpp"

using namespace lodestone::service;

namespace
{

std::string write(const char *text)
{
	char path[] = "/tmp/lodestone-config-XXXXXX";
	const int fd = mkstemp(path);
	assert_true(fd >= 0);
	FILE *f = fdopen(fd, "w");
	std::fputs(text, f);
	std::fclose(f);
	return path;
}

std::string error_of(const char *text)
{
	const std::string p = write(text);
	std::string what;
	try {
		(void)load_config(p);
	} catch (const ConfigError &e) {
		what = e.what();
	}
	unlink(p.c_str());
	return what.empty() ? what : what.substr(p.size()); // from ":LINE: ..."
}

void test_keys_set_what_they_name(void **)
{
	const std::string p = write("# a gateway\n"
				    "workers = 3\n"
				    "estimator.particles = 1000   # fewer for a Pi\n"
				    "estimator.seed = 42\n"
				    "estimator.range_sigma_m = 0.08\n"
				    "rate.messages_per_s = 0\n"
				    "pose.after_range = false\n"
				    "align.relay_latency_ms = 20\n"
				    "map.half_life_days = 7\n"
				    "store.record = yes\n"
				    "mqtt.prefix = site/lodestone\n");
	const ServiceConfig c = load_config(p);
	unlink(p.c_str());
	assert_int_equal(c.workers, 3);
	assert_int_equal(c.estimator.particles, 1000);
	assert_int_equal(c.estimator.seed, 42);
	assert_float_equal(c.estimator.range.sigma_m, 0.08, 1e-12);
	assert_float_equal(c.rate_per_s, 0, 0);
	assert_false(c.session.pose_after_range);
	assert_true(c.session.pose_every_vio);
	assert_int_equal(c.session.relay_latency_us, 20000);
	assert_float_equal(c.map_half_life_days, 7, 0);
	assert_true(c.store_record);
	assert_string_equal(c.mqtt_prefix.c_str(), "site/lodestone");
	// the estimator keys are kept for recordings, as given
	assert_int_equal(c.estimator_keys.size(), 3);
	assert_string_equal(c.estimator_keys[0].first.c_str(), "particles");
}

void test_mistakes_name_file_line_and_key(void **)
{
	assert_string_equal(error_of("workers = 2\nworkers = 3\n").c_str(),
			    ":2: key 'workers': given twice");
	assert_string_equal(error_of("\n\nno.such = 1\n").c_str(),
			    ":3: key 'no.such': unknown key");
	assert_string_equal(error_of("rate.burst = 0\n").c_str(),
			    ":1: key 'rate.burst': expected a number in [1, 1e+08], got '0'");
	assert_string_equal(error_of("workers = 2.5\n").c_str(),
			    ":1: key 'workers': expected an integer, got '2.5'");
	assert_string_equal(error_of("store.record = maybe\n").c_str(),
			    ":1: key 'store.record': expected 0 or 1 (true/false), got 'maybe'");
	assert_int_equal(
		error_of("estimator.particles = 0\n").find(":1: key 'estimator.particles': "), 0);
	assert_string_equal(error_of("just words\n").c_str(),
			    ":1: expected 'key = value', found 'just words'");
	assert_string_equal(error_of("estimator.scalar = float\n").c_str(),
			    ":1: key 'estimator.scalar': expected fixed or double, got 'float'");
}

void test_tls_needs_both_files(void **)
{
	const std::string e = error_of("tls.cert = /x.pem\n");
	assert_true(e.find("tls.cert and tls.key go together") != std::string::npos);
}

} // namespace

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_keys_set_what_they_name),
		cmocka_unit_test(test_mistakes_name_file_line_and_key),
		cmocka_unit_test(test_tls_needs_both_files),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
