// SPDX-License-Identifier: BSD-3-Clause
//
// lodestoned's configuration file: every key sets what it says, and every mistake names the
// file, the line and the key.
#include <cstdio>
#include <string>
#include <unistd.h>
#include <vector>

#include "core/config_keys.hpp"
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

std::string password_of(const char *text)
{
	const std::string p = write(text);
	const ServiceConfig c = load_config(p);
	unlink(p.c_str());
	return c.mqtt_password;
}

// A '#' starts a comment, except inside double quotes: a broker password may hold one.
void test_quoted_values_may_hold_a_hash(void **)
{
	assert_string_equal(password_of("mqtt.password = a # comment\n").c_str(), "a");
	assert_string_equal(password_of("mqtt.password = \"a#b\"  # comment\n").c_str(), "a#b");
	assert_string_equal(password_of("mqtt.password = \" a\\\"b\\\\ \"\r\n").c_str(),
			    " a\"b\\ ");
	assert_string_equal(password_of("mqtt.password = ab\"c\n").c_str(), "ab\"c");
	assert_string_equal(password_of("# mqtt.password = \"x\"\n").c_str(), "");
	assert_string_equal(password_of("mqtt.password = \"\"\n").c_str(), "");
	assert_string_equal(error_of("mqtt.password = \"a#b\n").c_str(),
			    ":1: key 'mqtt.password': no closing quote");
	assert_string_equal(
		error_of("\nmqtt.password = \"a\" b\n").c_str(),
		":2: key 'mqtt.password': expected a comment or nothing after the closing quote, "
		"found 'b'");
	assert_string_equal(
		error_of("mqtt.password = \"a\\nb\"\n").c_str(),
		":1: key 'mqtt.password': in quotes, a backslash must be followed by \" or \\");
	assert_string_equal(error_of("workers # = 2\n").c_str(),
			    ":1: expected 'key = value', found 'workers'");
	// the printed form reads back as what it quotes, and plain values stay plain
	for (const char *v : {"a#b", "\"q\"", " lead", "trail\t", "back\\slash", "plain"}) {
		const std::string line = "mqtt.password = " + quote_config_value(v) + "\n";
		assert_string_equal(password_of(line.c_str()).c_str(), v);
	}
	assert_string_equal(quote_config_value("back\\slash").c_str(), "back\\slash");
	assert_string_equal(quote_config_value("a#b").c_str(), "\"a#b\"");
}

void test_tls_needs_both_files(void **)
{
	const std::string e = error_of("tls.cert = /x.pem\n");
	assert_true(e.find("tls.cert and tls.key go together") != std::string::npos);
}

// The keys of a config_reference() text, in order.
std::vector<std::string> keys_of(const std::string &text)
{
	std::vector<std::string> k;
	std::size_t at = 0;
	while (at < text.size()) {
		const std::size_t end = text.find('\n', at);
		const std::string line = text.substr(at, end - at);
		at = end == std::string::npos ? text.size() : end + 1;
		if (!line.empty() && line[0] != '#') {
			k.push_back(line.substr(0, line.find(" = ")));
		}
	}
	return k;
}

// What `lodestoned --config-keys` prints is a config file: it loads, it names every key once
// with the value a missing key has, and numbers come back to the last bit.
void test_the_key_reference_is_a_config_file_of_the_defaults(void **)
{
	const ServiceConfig d;
	const std::string text = config_reference();
	const std::vector<std::string> keys = keys_of(text);
	// every key once: the service's own, seed and scalar, and the estimator's
	std::size_t want =
		service_config_keys().size() + 2 + lodestone::estimator_config_keys().size();
	assert_int_equal(keys.size(), want);
	for (std::size_t i = 0; i < keys.size(); i++) {
		for (std::size_t j = 0; j < i; j++) {
			assert_string_not_equal(keys[i].c_str(), keys[j].c_str());
		}
	}
	const std::string p = write(text.c_str());
	const ServiceConfig c = load_config(p);
	unlink(p.c_str());
	for (const auto &k : keys) {
		const std::string v = get_config(c, k);
		if (v != get_config(d, k)) {
			fail_msg("%s: '%s' read back, '%s' by default", k.c_str(), v.c_str(),
				 get_config(d, k).c_str());
		}
	}
	// 1/0.98 is no short decimal: the text must still read back as exactly it
	assert_true(c.estimator.scale_prior_mean == d.estimator.scale_prior_mean);
	assert_true(text.find("estimator.scale_prior_mean = 1.0204081632653061 ") !=
		    std::string::npos);
	assert_true(text.find("\nalign.relay_latency_ms = 0 ") != std::string::npos);
	assert_string_equal(get_config(c, "no.such").c_str(), "");
}

// A changed configuration, printed and loaded again, is the same configuration.
void test_a_changed_config_reads_back_exactly(void **)
{
	ServiceConfig c;
	const char *const changes[][2] = {
		{"align.relay_latency_ms", "20"},      {"estimator.range_sigma_m", "0.1"},
		{"estimator.scalar", "double"},        {"estimator.seed", "7"},
		{"estimator.use_nlos_hint", "0"},      {"estimator.particles", "2500"},
		{"mqtt.prefix", "site-b/lodestone"},   {"store.synchronous_full", "1"},
		{"tls.cert", "/etc/lodestone/gw.pem"}, {"tls.key", "/etc/lodestone/gw.key"},
		{"map.half_life_days", "0.3"},         {"mqtt.password", "s3cr#t \"x\""},
	};
	for (const auto &kv : changes) {
		assert_string_equal(set_config(c, kv[0], kv[1]).c_str(), "");
		assert_string_equal(get_config(c, kv[0]).c_str(), kv[1]);
	}
	assert_int_equal(c.session.relay_latency_us, 20000);
	const std::string text = config_reference(c);
	const std::string p = write(text.c_str());
	const ServiceConfig r = load_config(p);
	unlink(p.c_str());
	for (const auto &k : keys_of(text)) {
		assert_string_equal(get_config(r, k).c_str(), get_config(c, k).c_str());
	}
	assert_int_equal(r.session.relay_latency_us, 20000);
	assert_true(r.estimator.scalar == lodestone::Scalar::dbl);
	assert_false(r.estimator.use_nlos_hint);
}

} // namespace

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_keys_set_what_they_name),
		cmocka_unit_test(test_mistakes_name_file_line_and_key),
		cmocka_unit_test(test_quoted_values_may_hold_a_hash),
		cmocka_unit_test(test_tls_needs_both_files),
		cmocka_unit_test(test_the_key_reference_is_a_config_file_of_the_defaults),
		cmocka_unit_test(test_a_changed_config_reads_back_exactly),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
