// SPDX-License-Identifier: BSD-3-Clause
//
// lodestoned's configuration file: one `key = value` per line, `#` starts a comment, and a
// value in double quotes may hold a `#` (`mqtt.password = "a#b"`, with \" and \\ inside). Keys
// `estimator.NAME` are the estimator's tunables (core/config_keys.hpp — the same names the
// CLI's --set takes); the others are the service's own, listed in config.cpp with their ranges
// and in daemon/README.md. An unknown key, a bad value or a key given twice is an error naming
// the file, the line and the key.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "core/estimator.hpp"
#include "session/crowd_map.hpp"
#include "session/session_core.hpp"

namespace lodestone::service
{

class ConfigError : public std::runtime_error
{
      public:
	using std::runtime_error::runtime_error;
};

struct ServiceConfig {
	EstimatorConfig estimator;
	/// estimator keys as given (recorded with each session recording)
	std::vector<std::pair<std::string, std::string>> estimator_keys;
	session::SessionOptions session;
	session::CrowdMapParams map;

	int workers = 0;                     ///< filter threads; 0: one per CPU
	std::size_t session_queue = 1024;    ///< inputs waiting per session (then TCP backpressure)
	std::size_t conn_out_bytes = 262144; ///< bytes waiting per connection (then drops)
	std::size_t conn_sndbuf = 65536;     ///< kernel send buffer per connection (0: default)
	double rate_per_s = 1000;            ///< messages per second per connection; 0: no limit
	double rate_burst = 2000;
	double linger_s = 300;      ///< a disconnected session waits this long for its device
	double hello_timeout_s = 5; ///< a connection must say Hello within this
	std::size_t max_connections = 1024;
	std::size_t max_sessions_per_token = 64; ///< sub-devices "ID:N" under one token

	bool map_contribute = true;
	bool map_refresh_on_reinit = false; ///< a re-initializing session takes the newest map
	double map_chunk_s = 0.5;           ///< contributions travel in chunks of this much time
	double map_publish_s = 2;           ///< a new map version at most this often
	double map_decay_every_s = 600;
	double map_half_life_days = 30;
	/// a rolled-back segment's state (tombstone) leaves the broker this long after the
	/// rollback; gateways keep their own record of it [days]
	double map_tombstone_days = 180;
	std::size_t map_snapshots_keep = 16;
	/// Fit each session's residual hard iron from its map observations (fit_hard_iron) and
	/// keep it as a device calibration: accepted when at least this many cells saw the phone
	/// turned, the fit's weakest direction has at least this much information, and removing
	/// it takes at least this share off the field's residual about the cells' means (where
	/// the offset explains less, soft iron or the field's variation within cells dominate and
	/// the fitted offset is not the phone's).
	bool map_calibrate = true;
	int map_calibration_min_cells = 10;
	double map_calibration_min_information = 20;
	double map_calibration_min_gain = 0.25;
	/// A session's map observations kept for its fit and recalibration, at most (144 bytes
	/// each with its row index: 1.7 MB); past that, thinned within each chunk's cell (RowThinned).
	std::size_t map_calibration_observations = 12000;

	int store_flush_ms = 200; ///< commit interval of the store writer
	bool store_sync_full = false;
	bool store_record = false; ///< record every session (replay with --format lodestone)

	std::string tls_cert, tls_key; ///< PEM files: the TCP listener speaks TLS

	std::string mqtt_prefix = "lodestone";
	std::string gateway_id; ///< default: the host name
	double mqtt_pose_hz = 2;
	double mqtt_stats_s = 2;
	std::string mqtt_ca, mqtt_cert, mqtt_key, mqtt_username, mqtt_password;
	bool mqtt_sync = true; ///< share content and the map with other gateways
	/// after a connect, how long to collect the broker's retained copies of our own states
	/// before republishing what it lacks [s]
	double mqtt_sync_settle_s = 2;

	std::string beacons_file; ///< deploy.csv (id,x,y,z) imported into the store at start
	bool log_map_chunks = false;
	int log_level = 1; ///< 0 errors, 1 info, 2 debug

	// hardware transports (service/hw_links.hpp)
	bool usb_bridge = false;
	int usb_vid = 0, usb_pid = 0;
	std::string hid_device; ///< empty: no HID tag reader
	int hid_vid = 0x1d6b, hid_pid = 0x0104;
	std::string hid_path;
	std::string can_interface; ///< empty: no CAN gateway
	bool can_discover = true;
	int can_antenna_delay = 16436; ///< firmware/app/config.c's default [ticks]
	int can_tdma_slot_us = 40000;
	int can_channel = 2;
};

/// @throws ConfigError "FILE:LINE: key 'K': why"
ServiceConfig load_config(const std::string &path);

/// Apply one line's key and value (the file parser's core, for tests).
/// @return empty on success, else why not
std::string set_config(ServiceConfig &c, const std::string &key, const std::string &value);

struct ServiceKey {
	const char *name;
	const char *help;
};
const std::vector<ServiceKey> &service_config_keys();

/// @p key's value in @p c, as set_config reads it back exactly (estimator keys too); empty if
/// the key is unknown.
std::string get_config(const ServiceConfig &c, const std::string &key);

/// @p v as a configuration file holds it: as it is, or in double quotes (with \" and \\) when it
/// holds a '#' or a quote, or begins or ends with blanks.
std::string quote_config_value(const std::string &v);

/// Every key with its value in @p c and its help, one "key = value  # help" line each, under a
/// comment: a configuration file that load_config reads back as @p c (`lodestoned
/// --config-keys` prints it for the defaults).
std::string config_reference(const ServiceConfig &c = ServiceConfig{});

} // namespace lodestone::service
