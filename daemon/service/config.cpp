// SPDX-License-Identifier: BSD-3-Clause
#include "service/config.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>

#include "core/config_keys.hpp"

namespace lodestone::service
{

namespace
{

struct Key {
	ServiceKey key;
	enum Kind {
		num,
		integer,
		flag,
		text
	} kind;
	double min, max;
	std::function<void(ServiceConfig &, double, const std::string &)> set;
	std::function<std::string(const ServiceConfig &)> get;
};

#define NUMK(name, lo, hi, field, help)                                                       \
	Key                                                                                   \
	{                                                                                     \
		{name, help}, Key::num, lo, hi,                                               \
			[](ServiceConfig &c, double v, const std::string &) { c.field = v; }, \
			[](const ServiceConfig &c) {                                          \
				return format_config_number(static_cast<double>(c.field));    \
			}                                                                     \
	}
#define INTK(name, lo, hi, field, help)                                                    \
	Key                                                                                \
	{                                                                                  \
		{name, help}, Key::integer, lo, hi,                                        \
			[](ServiceConfig &c, double v, const std::string &) {              \
				c.field = static_cast<decltype(c.field)>(v);               \
			},                                                                 \
			[](const ServiceConfig &c) {                                       \
				return format_config_number(static_cast<double>(c.field)); \
			}                                                                  \
	}
#define FLAGK(name, field, help)                                                                   \
	Key                                                                                        \
	{                                                                                          \
		{name, help}, Key::flag, 0, 1,                                                     \
			[](ServiceConfig &c, double v, const std::string &) { c.field = v != 0; }, \
			[](const ServiceConfig &c) { return std::string(c.field ? "1" : "0"); }    \
	}
#define TEXTK(name, field, help)                                                             \
	Key                                                                                  \
	{                                                                                    \
		{name, help}, Key::text, 0, 0,                                               \
			[](ServiceConfig &c, double, const std::string &s) { c.field = s; }, \
			[](const ServiceConfig &c) { return std::string(c.field); }          \
	}

const std::vector<Key> &table()
{
	static const std::vector<Key> t = {
		INTK("workers", 0, 256, workers, "filter threads (0: one per CPU)"),
		INTK("session.queue", 16, 1 << 20, session_queue,
		     "inputs waiting per session before the connection is paused"),
		INTK("connection.out_bytes", 4096, 1 << 26, conn_out_bytes,
		     "bytes waiting to be sent per connection before poses are dropped"),
		INTK("connection.sndbuf", 0, 1 << 26, conn_sndbuf,
		     "kernel send buffer per connection [bytes] (0: the kernel's default); small "
		     "keeps a slow phone's poses from going stale in the kernel"),
		NUMK("rate.messages_per_s", 0, 1e7, rate_per_s,
		     "messages per second per connection (0: no limit)"),
		NUMK("rate.burst", 1, 1e8, rate_burst, "rate limit bucket size [messages]"),
		NUMK("session.linger_s", 0, 86400, linger_s,
		     "how long a disconnected session waits for its device [s]"),
		NUMK("session.hello_timeout_s", 0.1, 3600, hello_timeout_s,
		     "a connection must send Hello within this [s]"),
		INTK("session.max_connections", 1, 1 << 20, max_connections, "open connections"),
		INTK("session.max_per_token", 1, 1 << 16, max_sessions_per_token,
		     "sub-devices (ID:N) one token may open"),
		FLAGK("pose.every_vio", session.pose_every_vio,
		      "answer every VioPose with a pose once initialized"),
		FLAGK("pose.after_range", session.pose_after_range,
		      "answer every RangeReport with a pose once initialized"),
		// given in ms, kept in µs
		Key{{"align.relay_latency_ms",
		     "tag -> phone relay latency for clock alignment [ms]"},
		    Key::num,
		    0,
		    10000,
		    [](ServiceConfig &c, double v, const std::string &) {
			    c.session.relay_latency_us = static_cast<std::int64_t>(v * 1000.0);
		    },
		    [](const ServiceConfig &c) {
			    return format_config_number(
				    static_cast<double>(c.session.relay_latency_us) / 1000.0);
		    }},
		FLAGK("map.contribute", map_contribute, "converged sessions build the shared map"),
		FLAGK("map.refresh_on_reinit", map_refresh_on_reinit,
		      "a re-initializing session takes the newest map"),
		NUMK("map.cell_m", 0.05, 10, map.cell_m, "finest map cell [m]"),
		INTK("map.levels", 1, 8, map.levels, "map pyramid levels"),
		NUMK("map.chunk_s", 0.05, 60, map_chunk_s, "contribution chunk length [s]"),
		NUMK("map.publish_s", 0.05, 3600, map_publish_s,
		     "new map version at most every [s]"),
		NUMK("map.segment_s", 1, 3600, map.segment_s, "contribution segment length [s]"),
		NUMK("map.decay_every_s", 1, 1e7, map_decay_every_s, "decay interval [s]"),
		NUMK("map.tombstone_days", 0.0001, 1e5, map_tombstone_days,
		     "a rolled-back segment's retained state leaves the broker after [days]"),
		NUMK("map.half_life_days", 0.0001, 1e5, map_half_life_days,
		     "half-life of a contribution [days]"),
		NUMK("map.new_device_weight", 0, 1, map.new_device_weight,
		     "weight of a device never judged"),
		NUMK("map.reward", 0, 1, map.reward, "weight gained per consistent session"),
		NUMK("map.penalty", 0, 1, map.penalty, "weight factor per inconsistent session"),
		NUMK("map.session_cell_cap", 0.1, 1e6, map.session_cell_cap,
		     "most weight one session adds to one cell"),
		NUMK("map.inconsistent_deg", 1, 180, map.inconsistent_deg,
		     "session bias that rolls it back [deg]"),
		NUMK("map.consistent_deg", 0.1, 180, map.consistent_deg,
		     "session bias below which it earns trust [deg]"),
		NUMK("map.min_compare", 1, 1e9, map.min_compare,
		     "compared observations before a session is judged"),
		NUMK("map.change_deg", 1, 180, map.change_deg,
		     "disagreement that marks a changed cell [deg]"),
		NUMK("map.change_decay", 0, 1, map.change_decay,
		     "factor on a changed cell's old data"),
		INTK("map.lost_rollback_segments", 0, 1000, map.lost_rollback_segments,
		     "segments rolled back when a session's estimator collapses"),
		INTK("map.snapshots_keep", 1, 100000, map_snapshots_keep,
		     "map versions kept as snapshots"),
		FLAGK("map.calibrate", map_calibrate,
		      "fit each session's residual hard iron and keep it per device"),
		INTK("map.calibration_min_cells", 1, 100000, map_calibration_min_cells,
		     "cells seen turned before a fit counts"),
		NUMK("map.calibration_min_information", 0, 1e9, map_calibration_min_information,
		     "information of a fit's weakest direction before it counts"),
		NUMK("map.calibration_min_gain", 0, 1, map_calibration_min_gain,
		     "share of the field residual a fit must remove to count"),
		INTK("map.calibration_observations", 1, 10000000, map_calibration_observations,
		     "map observations a session keeps for its calibration, at most"),
		INTK("store.flush_ms", 1, 60000, store_flush_ms, "store commit interval [ms]"),
		FLAGK("store.synchronous_full", store_sync_full,
		      "fsync every commit (survives power loss, slower)"),
		FLAGK("store.record", store_record, "record every session"),
		TEXTK("tls.cert", tls_cert, "PEM certificate: the listener speaks TLS"),
		TEXTK("tls.key", tls_key, "PEM private key of tls.cert"),
		TEXTK("mqtt.prefix", mqtt_prefix, "topic prefix"),
		TEXTK("mqtt.gateway_id", gateway_id, "this gateway's name (default: host name)"),
		NUMK("mqtt.pose_hz", 0, 1000, mqtt_pose_hz, "device poses per second on MQTT"),
		NUMK("mqtt.stats_s", 0.1, 86400, mqtt_stats_s, "link statistics interval [s]"),
		TEXTK("mqtt.ca", mqtt_ca, "CA file: connect to the broker with TLS"),
		TEXTK("mqtt.cert", mqtt_cert, "client certificate (PEM) for the broker"),
		TEXTK("mqtt.key", mqtt_key, "client key (PEM) for the broker"),
		TEXTK("mqtt.username", mqtt_username, "broker user name"),
		TEXTK("mqtt.password", mqtt_password, "broker password"),
		FLAGK("mqtt.sync", mqtt_sync,
		      "share content and the map with other gateways over MQTT"),
		NUMK("mqtt.sync_settle_s", 0, 600, mqtt_sync_settle_s,
		     "after a connect, wait this long for the broker's retained copies of our "
		     "states, then republish what it lacks [s]"),
		TEXTK("beacons.file", beacons_file, "deploy.csv (id,x,y,z) imported at start"),
		FLAGK("log.map_chunks", log_map_chunks, "log every map chunk committed (tests)"),
		INTK("log.level", 0, 2, log_level, "0 errors, 1 info, 2 debug"),
		FLAGK("usb.bridge", usb_bridge,
		      "phones on a USB cable (libusb bridge) become device connections"),
		INTK("usb.vid", 0, 65535, usb_vid, "USB phone vendor id (0: any)"),
		INTK("usb.pid", 0, 65535, usb_pid, "USB phone product id (0: any)"),
		TEXTK("hid.device", hid_device,
		      "read a USB HID tag (hidapi); its ranges go to this device's session"),
		INTK("hid.vid", 0, 65535, hid_vid, "HID tag vendor id"),
		INTK("hid.pid", 0, 65535, hid_pid, "HID tag product id"),
		TEXTK("hid.path", hid_path, "HID tag hidraw node (instead of enumerating)"),
		TEXTK("can.interface", can_interface,
		      "beacons' CAN backbone (SocketCAN + ISO-TP): health in, config out"),
		FLAGK("can.discover", can_discover, "listen to beacons not in the store too"),
		INTK("can.antenna_delay", 0, 65535, can_antenna_delay,
		     "antenna delay pushed when the store has none [ticks]"),
		INTK("can.tdma_slot_us", 1000, 10000000, can_tdma_slot_us, "TDMA slot pushed [us]"),
		INTK("can.channel", 1, 7, can_channel, "UWB channel pushed"),
	};
	return t;
}

std::string trim(const std::string &s)
{
	const auto b = s.find_first_not_of(" \t\r");
	if (b == std::string::npos) {
		return "";
	}
	const auto e = s.find_last_not_of(" \t\r");
	return s.substr(b, e - b + 1);
}

std::string fmt(double v)
{
	char b[32];
	std::snprintf(b, sizeof(b), "%g", v);
	return b;
}

} // namespace

const std::vector<ServiceKey> &service_config_keys()
{
	static const std::vector<ServiceKey> k = [] {
		std::vector<ServiceKey> v;
		for (const auto &e : table()) {
			v.push_back(e.key);
		}
		return v;
	}();
	return k;
}

std::string set_config(ServiceConfig &c, const std::string &key, const std::string &value)
{
	if (key == "estimator.seed" || key == "estimator.scalar") {
		// the two the CLI takes as --seed and --scalar (not in core/config_keys)
		if (key == "estimator.scalar") {
			if (value != "fixed" && value != "double") {
				return "expected fixed or double, got '" + value + "'";
			}
			c.estimator.scalar = value == "fixed" ? Scalar::fixed : Scalar::dbl;
		} else {
			char *end = nullptr;
			errno = 0;
			const unsigned long long v = std::strtoull(value.c_str(), &end, 10);
			if (value.empty() || *end != '\0' || errno == ERANGE || value[0] == '-' ||
			    v > (1ull << 62)) {
				return "expected an integer in [0, 2^62], got '" + value + "'";
			}
			c.estimator.seed = v;
		}
		c.estimator_keys.emplace_back(key.substr(10), value);
		return "";
	}
	if (key.rfind("estimator.", 0) == 0) {
		const std::string k = key.substr(10);
		std::string err = set_estimator_config(c.estimator, k, value);
		if (err.empty()) {
			c.estimator_keys.emplace_back(k, value);
		}
		return err;
	}
	for (const auto &e : table()) {
		if (key != e.key.name) {
			continue;
		}
		if (e.kind == Key::text) {
			e.set(c, 0, value);
			return "";
		}
		char *end = nullptr;
		errno = 0;
		double v = std::strtod(value.c_str(), &end);
		if (e.kind == Key::flag) {
			if (value == "true" || value == "yes" || value == "on") {
				v = 1;
			} else if (value == "false" || value == "no" || value == "off") {
				v = 0;
			} else if (value.empty() || *end != '\0' || (v != 0 && v != 1)) {
				return "expected 0 or 1 (true/false), got '" + value + "'";
			}
			e.set(c, v, value);
			return "";
		}
		if (value.empty() || *end != '\0' || errno == ERANGE || !std::isfinite(v) ||
		    v < e.min || v > e.max) {
			return std::string("expected ") +
			       (e.kind == Key::integer ? "an integer" : "a number") + " in [" +
			       fmt(e.min) + ", " + fmt(e.max) + "], got '" + value + "'";
		}
		if (e.kind == Key::integer && v != std::floor(v)) {
			return "expected an integer, got '" + value + "'";
		}
		e.set(c, v, value);
		return "";
	}
	return "unknown key";
}

std::string get_config(const ServiceConfig &c, const std::string &key)
{
	if (key == "estimator.scalar") {
		return c.estimator.scalar == Scalar::fixed ? "fixed" : "double";
	}
	if (key == "estimator.seed") {
		return std::to_string(c.estimator.seed);
	}
	if (key.rfind("estimator.", 0) == 0) {
		return get_estimator_config(c.estimator, key.substr(10));
	}
	for (const auto &e : table()) {
		if (key == e.key.name) {
			return e.get(c);
		}
	}
	return {};
}

std::string quote_config_value(const std::string &v)
{
	const bool plain = v.find_first_of("#\"") == std::string::npos && trim(v) == v;
	if (plain) {
		return v;
	}
	std::string q = "\"";
	for (const char ch : v) {
		if (ch == '"' || ch == '\\') {
			q += '\\';
		}
		q += ch;
	}
	return q + '"';
}

namespace
{

// The value of a line's "= value" part: up to a '#' and trimmed, or, when it starts with a
// double quote, what the quotes hold, with \" and \\ standing for " and \ (so that a password
// may hold a '#'). After the closing quote only a comment may follow. Returns the error, or "".
std::string parse_value(const std::string &rest, std::string &value)
{
	const std::size_t b = rest.find_first_not_of(" \t\r");
	if (b == std::string::npos || rest[b] != '"') {
		value = trim(rest.substr(0, rest.find('#')));
		return "";
	}
	value.clear();
	std::size_t i = b + 1;
	for (; i < rest.size() && rest[i] != '"'; i++) {
		if (rest[i] == '\\') {
			if (i + 1 == rest.size() || (rest[i + 1] != '"' && rest[i + 1] != '\\')) {
				return "in quotes, a backslash must be followed by \" or \\";
			}
			i++;
		}
		value += rest[i];
	}
	if (i == rest.size()) {
		return "no closing quote";
	}
	const std::string after = trim(rest.substr(i + 1));
	if (!after.empty() && after[0] != '#') {
		return "expected a comment or nothing after the closing quote, found '" + after +
		       "'";
	}
	return "";
}

} // namespace

std::string config_reference(const ServiceConfig &c)
{
	std::string out =
		"# lodestoned's configuration keys (lodestoned --config FILE), each with its\n"
		"# value here and what it does. Every line reads back as it is.\n";
	auto line = [&](const std::string &key, const char *help) {
		std::string kv = key + " = " + quote_config_value(get_config(c, key));
		kv.resize(std::max<std::size_t>(kv.size() + 1, 44), ' ');
		out += kv + "# " + help + "\n";
	};
	for (const auto &e : table()) {
		line(e.key.name, e.key.help);
	}
	line("estimator.seed", "the filters' random seed (as --seed)");
	line("estimator.scalar", "fixed | double (as --scalar)");
	for (const auto &k : estimator_config_keys()) {
		line(std::string("estimator.") + k.name, k.help);
	}
	return out;
}

ServiceConfig load_config(const std::string &path)
{
	std::ifstream in(path);
	if (!in) {
		throw ConfigError(path + ": cannot open");
	}
	ServiceConfig c;
	std::vector<std::string> seen;
	std::string line;
	std::size_t no = 0;
	while (std::getline(in, line)) {
		no++;
		// a '#' before the '=' makes the rest a comment; after it, parse_value decides
		const auto eq = line.find_first_of("#=");
		const bool has_eq = eq != std::string::npos && line[eq] == '=';
		if (!has_eq) {
			line = trim(line.substr(0, eq));
			if (line.empty()) {
				continue;
			}
		}
		// "FILE:LINE: " + what, built by appending (no temporaries in the loop)
		auto fail = [&](std::initializer_list<std::string> parts) {
			std::string m = path;
			m += ':';
			m += std::to_string(no);
			m += ": ";
			for (const auto &x : parts) {
				m += x;
			}
			throw ConfigError(m);
		};
		if (!has_eq) {
			fail({"expected 'key = value', found '", line, "'"});
		}
		const std::string key = trim(line.substr(0, eq));
		if (key.empty()) {
			fail({"missing key before '='"});
		}
		std::string value;
		if (const std::string bad = parse_value(line.substr(eq + 1), value); !bad.empty()) {
			fail({"key '", key, "': ", bad});
		}
		for (const auto &s : seen) {
			if (s == key) {
				fail({"key '", key, "': given twice"});
			}
		}
		seen.push_back(key);
		const std::string err = set_config(c, key, value);
		if (!err.empty()) {
			fail({"key '", key, "': ", err});
		}
	}
	if (c.tls_cert.empty() != c.tls_key.empty()) {
		throw ConfigError(path + ": tls.cert and tls.key go together");
	}
	return c;
}

} // namespace lodestone::service
