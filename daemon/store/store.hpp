// SPDX-License-Identifier: BSD-3-Clause
//
// The daemon's store: one SQLite database in WAL mode (schema in store.cpp, version 4). What
// lives there: devices and their tokens (SHA-256 only, never the token itself) and their
// magnetometers' calibrations, beacons and their latest health, the shared AR content, the
// crowd-sourced magnetic map — its cells, the (segment, cell) contributions that sum to them,
// its version history and snapshots — the sessions, and optional session recordings.
//
// Crash safety: every change is part of a transaction, and the map's cells and contributions
// change in the same transaction, so after a kill -9 at any moment the database opens at the
// last commit, with every cell equal to the sum of its contributions. WAL with
// synchronous=NORMAL makes a commit durable against a process crash (the OS has it); against
// power loss the last commits may go (`store.synchronous = full` in the config closes that).
//
// Threads: a Store is one connection; use it from one thread at a time. The daemon has one
// writer thread (StoreWriter) and a read connection on its I/O thread; the CLI opens its own.
// Errors are StoreError, naming the file and the failed statement.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "core/magmap.hpp"
#include "ls_msg.h"
#include "session/content_book.hpp"
#include "session/crowd_map.hpp"

struct sqlite3;
struct sqlite3_stmt;

namespace lodestone::store
{

class StoreError : public std::runtime_error
{
      public:
	using std::runtime_error::runtime_error;
};

struct Device {
	std::string id;
	session::Role role = session::Role::phone;
	std::uint64_t created_us = 0;
	std::uint64_t revoked_us = 0; ///< 0: valid
	double weight = -1;           ///< map trust; < 0: not judged yet
};

/// A device calibration another gateway fitted and shared (DeviceCalibrations over MQTT).
struct RemoteCalibration {
	std::string origin;
	std::uint64_t revision = 0; ///< the origin's revision of that device's state
	DeviceCalibration c;        ///< with its device
};

struct SessionRecording {
	std::uint64_t session = 0;
	std::string device;
	std::string config; ///< estimator keys applied, "key=value" lines
	std::uint32_t map_version = 0;
	std::uint64_t started_us = 0;
	std::vector<std::uint8_t> frames;
};

/// Devices ids: 1-24 characters of [A-Za-z0-9._-] (room for ":N" sub-devices in 32).
bool valid_device_id(const std::string &id);

/// @p name is device @p id itself or one of its sub-devices "ID:N" (one token, many phones).
bool is_device_or_sub(const std::string &id, const std::string &name);

/// SHA-256 of @p token, lowercase hex.
std::string token_digest(const std::string &token);

/// Current time [µs since the epoch] (CLOCK_REALTIME).
std::uint64_t now_us();

/// Encode / decode a MagMap snapshot (little-endian binary; see store.cpp).
std::vector<std::uint8_t> encode_map(const MagMap &m);
/// @throws StoreError on a damaged blob
MagMap decode_map(const std::vector<std::uint8_t> &blob);

class Store
{
      public:
	enum class Mode {
		create,    ///< open or create, migrate the schema
		existing,  ///< open an existing store read-write
		read_only, ///< open an existing store read-only
	};
	/// @throws StoreError
	Store(const std::string &path, Mode mode, bool synchronous_full = false);
	~Store();
	Store(const Store &) = delete;
	Store &operator=(const Store &) = delete;

	const std::string &path() const noexcept
	{
		return path_;
	}

	// ---- transactions (BEGIN IMMEDIATE: writers queue on the lock, readers never wait)
	void begin();
	void commit();
	void rollback() noexcept;

	// ---- meta
	std::optional<std::string> meta(const std::string &key);
	void set_meta(const std::string &key, const std::string &value);

	// ---- devices
	/// Create a device; @return its new token (64 hex characters). @throws StoreError if the
	/// id is invalid or taken
	std::string add_device(const std::string &id, session::Role role);
	std::optional<Device> device_by_token(const std::string &token);
	std::optional<Device> device(const std::string &id);
	bool revoke_device(const std::string &id, std::uint64_t at_us);
	std::vector<Device> devices();
	void set_device_weight(const std::string &id, double w);
	/// Replace the device calibrations of @p device (the full device id, "ID:N" for a
	/// sub-device) with @p cals; empty removes them.
	void put_device_calibrations(const std::string &device,
				     const std::vector<DeviceCalibration> &cals,
				     std::uint64_t at_us);
	/// Every stored device calibration (DeviceCalibration::device set), by device.
	std::vector<DeviceCalibration> device_calibrations();
	/// Replace what gateway @p origin last said of @p device's calibrations (its state
	/// @p revision); empty removes them.
	void put_remote_calibrations(const std::string &origin, const std::string &device,
				     std::uint64_t revision,
				     const std::vector<DeviceCalibration> &cals,
				     std::uint64_t at_us);
	/// Every calibration other gateways shared, by origin and device.
	std::vector<RemoteCalibration> remote_calibrations();

	// ---- beacons
	void put_beacon(const lodestone_v1_BeaconInfo &b, std::uint64_t at_us);
	std::vector<lodestone_v1_BeaconInfo> beacons();
	void put_beacon_health(const lodestone_v1_BeaconHealth &h, std::uint64_t at_us);
	/// The latest health of each beacon heard, with when it was stored (µs, now_us()).
	struct BeaconHealthRow {
		lodestone_v1_BeaconHealth health;
		std::uint64_t updated_us;
	};
	std::vector<BeaconHealthRow> beacon_health();

	// ---- content
	void put_anchor(const lodestone_v1_ContentAnchor &a);
	std::vector<lodestone_v1_ContentAnchor> anchors();

	// ---- map
	/// Write one delta of the crowd map, atomically with the caller's transaction, and, when
	/// @p version is not 0, record that version (it is the state after this delta).
	void apply_map_delta(const session::MapDelta &d, std::uint64_t version, std::size_t cells,
			     double total_weight, std::uint64_t at_us);
	/// Put the stored map into @p m (devices' weights, segments, contributions).
	/// @return the stored map version
	std::uint64_t load_map(session::CrowdMap &m);
	void put_map_snapshot(std::uint64_t version, const MagMap &m);
	std::optional<MagMap> map_snapshot(std::uint64_t version);
	/// Keep the newest @p keep snapshots and those recordings refer to.
	void prune_map_snapshots(std::size_t keep);

	// ---- sessions and recordings
	std::uint64_t max_session_id();
	void put_session(std::uint64_t id, const std::string &device, std::uint64_t started_us,
			 std::uint32_t map_version, bool recorded);
	void end_session(std::uint64_t id, std::uint64_t ended_us);
	void put_recording(std::uint64_t session, const std::string &config,
			   std::uint32_t map_version, std::uint64_t started_us);
	void append_recording(std::uint64_t session, std::uint32_t chunk,
			      const std::vector<std::uint8_t> &frames);
	std::optional<SessionRecording> recording(std::uint64_t session);
	std::vector<std::uint64_t> recorded_sessions();

	/// PRAGMA integrity_check: "ok" or the first problems.
	std::string integrity_check();

	sqlite3 *db() noexcept
	{
		return db_;
	}

      private:
	class Stmt;
	Stmt &stmt(int id, const char *sql);
	void exec(const char *sql);
	void schema5();
	void migrate();

	std::string path_;
	sqlite3 *db_ = nullptr;
	std::vector<std::unique_ptr<Stmt>> cache_;
};

} // namespace lodestone::store
