// SPDX-License-Identifier: BSD-3-Clause
//
// The web console: `lodestone console` listens to the broker that lodestoned publishes to
// (daemon/README.md, "MQTT") and serves a live page of it over HTTP: the beacons and their
// health, every phone's pose and trail, the crowd map as a heatmap, shared content, gateways.
//
//   Model        what the broker said, topic by topic (pure: no I/O, no clock; tested alone)
//   run_console  the process: libmosquitto's thread feeds a queue, one poll loop serves HTTP
//
// HTTP (GET and HEAD; one request per connection; POST for edits with --gateway):
//   /             the page (console.html, compiled in)
//   /api/state    {"console":{...},"topics":{TOPIC:{"payload":{...},"age_s":A}},"map":{...}}
//                 (a device's pose topic with "trail" too: Model::topics_json)
//   /api/events   Server-Sent Events: "state" (the above) first, then "msg" {"topic","payload"}
//                 per message, "map" at most once a second when it changed, "console" every 2 s
//   /api/content  POST, with --gateway and "Authorization: Bearer TOKEN" (the console's token):
//                 an application/x-www-form-urlencoded edit of one ContentAnchor: id (empty,
//                 with version 0: a new anchor, named here), version (the one edited from),
//                 x, y, z [m, beacon frame], qw, qx, qy, qz (default 1 0 0 0), payload (text),
//                 delete=1. Answered once the gateway has: 200 {"ok":true,"anchor":{...}}, or
//                 {"ok":false,"error":E,"text":T} with 400 invalid, 401 token, 403 read_only or
//                 permission, 404 not_found, 409 conflict (edited from an old version), 502
//                 gateway, 503 busy, 504 timeout.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "session/crowd_map.hpp"

namespace lodestone::console
{

/// Whether @p s is one JSON value (RFC 8259) and nothing else but white space; nesting deeper
/// than @p max_depth counts as not.
bool json_valid(std::string_view s, int max_depth = 64);

/// A string as a JSON string literal, quotes included.
std::string json_string(std::string_view s);

struct ModelLimits {
	std::size_t max_topics = 20000; ///< JSON topics kept; past that, new ones are dropped
	std::size_t max_payload =
		std::size_t{64} * 1024;    ///< larger JSON payloads are counted, not kept
	std::size_t max_segments = 100000; ///< map segments kept
	std::size_t max_trail = 200;       ///< positions kept per device (the page's trail)
};

class Model
{
      public:
	enum class Kind {
		json,      ///< a JSON topic's new payload (or its clearing): tell the clients
		map,       ///< a map segment's state changed
		ignored,   ///< outside the prefix, or gateway-to-gateway traffic other than the map
		malformed, ///< not what the topic carries: counted, skipped
		dropped,   ///< a new topic past max_topics: counted, skipped
	};

	explicit Model(std::string prefix, double cell_m = 0.3, ModelLimits lim = {});

	/// One message. @p now_s: any monotonic clock, for ages.
	Kind apply(const std::string &topic, const std::vector<std::uint8_t> &payload,
		   double now_s);

	/// {"topics":{...},"map":{...}} members (no braces), ages against @p now_s; a device's
	/// pose topic also carries "trail":[[x,y,age_s,"time_us"],...], its last max_trail
	/// positions (poses past initialization), oldest first
	std::string topics_json(double now_s, std::uint64_t now_us = 0) const;
	/// {"cell_m":C,"segments":S,"version":V,"cells":[[ix,iy,dir_rad,weight,R],...]}: the
	/// published segments' cells summed, each decayed as a gateway decays another gateway's
	/// segment: by 2^(−age / half-life), its age from its revision (the origin's clock [µs]) to
	/// @p now_us (wall clock [µs]). No decay with @p now_us 0 or half-life 0.
	std::string map_json(std::uint64_t now_us = 0) const;
	/// The gateways' map.half_life_days, for map_json's decay (0: the sums as published).
	/// Until @p fixed, a map/version that says the publishing gateway's half_life_days
	/// replaces it, as its cell_m replaces the cell size.
	void set_half_life_days(double d, bool fixed = false) noexcept
	{
		half_life_days_ = d > 0 ? d : 0;
		half_life_fixed_ = fixed;
	}
	double half_life_days() const noexcept
	{
		return half_life_days_;
	}
	/// {"topic":T,"payload":P} of a topic's current payload (null: cleared)
	std::string msg_json(const std::string &topic) const;

	std::uint64_t messages() const noexcept
	{
		return messages_;
	}
	std::uint64_t malformed() const noexcept
	{
		return malformed_;
	}
	std::uint64_t dropped() const noexcept
	{
		return dropped_;
	}
	std::size_t topics() const noexcept
	{
		return topics_.size();
	}
	std::size_t segments() const noexcept
	{
		return segments_.size();
	}
	double cell_m() const noexcept
	{
		return cell_m_;
	}
	/// The last malformed message: its topic and why.
	const std::string &last_malformed() const noexcept
	{
		return last_malformed_;
	}

      private:
	/// A device's position as one of its poses gave it: the page's trail, kept here so that
	/// a page loaded later (or again) starts with the walk so far.
	struct TrailPoint {
		double x = 0, y = 0, t = 0;
		std::string time_us;
	};
	struct Topic {
		std::string payload;
		double t = 0;
		std::vector<TrailPoint> trail; ///< device/ID/pose topics only, oldest first
	};
	void add_trail(Topic &t, double now_s) const;
	struct Segment {
		std::uint64_t revision = 0;
		std::vector<std::pair<session::CellKey, session::CellSums>> cells;
	};
	Kind bad(const std::string &topic, const char *why);

	std::string prefix_;
	double cell_m_;
	ModelLimits lim_;
	std::map<std::string, Topic> topics_;
	std::unordered_map<std::string, Segment> segments_; // "GATEWAY/SEGMENT"
	std::uint64_t map_version_ = 0;
	double half_life_days_ = 0;
	bool half_life_fixed_ = false;
	std::uint64_t messages_ = 0, malformed_ = 0, dropped_ = 0;
	std::string last_malformed_;
};

struct ConsoleOptions {
	std::string mqtt = "127.0.0.1:1883"; ///< the broker, HOST:PORT
	std::string listen = "127.0.0.1:8080";
	std::string prefix = "lodestone";
	double cell_m = 0.3; ///< until the broker's map/version says otherwise
	std::string ca_file, cert_file, key_file, username, password;
	double seconds = 0;        ///< > 0: exit after this long
	std::string snapshot;      ///< at exit, /api/state into this file
	std::string snapshot_html; ///< ... and the page with that state in it (no server needed)
	bool quiet = false;
	std::string gateway;    ///< lodestoned HOST:PORT: POST /api/content edits through it
	std::string token;      ///< a console (or admin) token, for the gateway and for edits
	std::string gateway_ca; ///< non-empty: TLS to the gateway, verified with this CA file
	/// the gateways' map.half_life_days (0: no decay shown), until map/version says theirs
	double map_half_life_days = 30;
	bool map_half_life_given = false; ///< given on the command line: map/version's is ignored
};

/// Serve until SIGINT/SIGTERM or opt.seconds. @return the exit status
/// @throws std::runtime_error when it cannot listen or the MQTT options are refused
int run_console(const ConsoleOptions &opt);

/// The compiled-in page (console.html).
extern const char *const kConsolePage;

/// The page with @p state_json in it, as a `<script id="lodestone-snapshot"
/// type="application/json">` element that the page draws instead of connecting: a picture of
/// one moment that opens from a file.
std::string snapshot_page(const std::string &state_json);

} // namespace lodestone::console
