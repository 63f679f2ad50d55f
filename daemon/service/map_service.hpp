// SPDX-License-Identifier: BSD-3-Clause
//
// MapService: the crowd-sourced map's thread. It owns the CrowdMap (session/crowd_map.hpp),
// takes contribution chunks and session events from the workers, writes every change to the
// store (one delta per batch, with the map version it makes), publishes a new map version —
// an immutable MagMap the workers hand to sessions — at most every `map.publish_s`, and
// decays the map every `map.decay_every_s`. With other gateways (MQTT bridges) it hands the
// states of its own changed segments to on_contribution at the same pace, and applies the
// others' (post_remote) through the same CrowdMap and store path.
//
// Device calibrations. A session that ends with its device's residual hard iron fitted
// (Worker) posts it here. Per device, one calibration per platform calibration state (platform
// biases within `estimator.mag_calibration_match_ut` are one state): a new fit is averaged into the one
// it belongs to, weighted by observations (capped, so a phone whose residual changes follows
// it), replaces it when the two are further apart than that same radius (the residual itself
// changed), or starts a new one (at most kMaxCalibrationsPerDevice, the least observed
// replaced); the session's contributions are then recalibrated with the result (its
// observations come with the fit). A session the map rejected gives its fit as well (the fit is
// the phone's own, and a residual can be why it was rejected); its rows stay rolled back.
// They are stored, published with the map (MagMap::calibrations, so a session applies the one
// matching its platform bias, and a recording's snapshot has what its session had), and
// dropped with a revoked device. With other gateways, each publishes the calibrations it fitted
// itself (on_calibrations, one device at a time) and keeps the others' (post_remote_calibrations,
// stored); the published map has, per device and calibration state, the average of them all,
// weighted by observations. Only own fits go out, so nothing echoes.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <variant>

#include "core/magmap.hpp"
#include "service/config.hpp"
#include "service/store_writer.hpp"
#include "session/crowd_map.hpp"
#include "session/map_sync.hpp"

namespace lodestone::service
{

/// The calibrations a map publishes: per device and calibration state (platform biases within
/// @p reach_ut), this gateway's own fit and every other gateway's, averaged by observations.
/// Fits whose residuals lie more than @p reach_ut apart are not averaged: the one with the
/// later since_us holds (the residual changed; on a tie, the one met first: the own fit).
/// Own fits come first, then the others' in key order.
std::vector<DeviceCalibration> merge_calibrations(
	const std::vector<DeviceCalibration> &own,
	const std::map<std::pair<std::string, std::string>, session::CalibrationState> &remote,
	double reach_ut);

/// Since when a fit of @p device made now under @p platform_bias holds: @p now_us, this
/// gateway's clock, but never at or before a fit of the same device and state (platform bias
/// within @p reach_ut) that the gateway already knows, its own or another gateway's. A fit made
/// after another one was seen is then newer than it (as with a Lamport clock) even where this
/// gateway's clock is behind: a Raspberry Pi has no real-time clock, and one that booted
/// without network time counts from 1970.
std::uint64_t
fit_since(const std::vector<DeviceCalibration> &own,
	  const std::map<std::pair<std::string, std::string>, session::CalibrationState> &remote,
	  const std::string &device, const double platform_bias[3], double reach_ut,
	  std::uint64_t now_us);

/// Whether another gateway holds a fit of @p fit's device and state whose residual lies more
/// than @p reach_ut from @p fit's and that is newer than @p fit (since_us): in the map
/// (merge_calibrations) that one would hold over @p fit.
bool outranked(
	const DeviceCalibration &fit,
	const std::map<std::pair<std::string, std::string>, session::CalibrationState> &remote,
	double reach_ut);

class MapService
{
      public:
	/// Called on the map thread after a new version was committed to the writer.
	using OnVersion =
		std::function<void(std::uint64_t version, std::size_t cells, double total_weight)>;

	/// Loads the stored map through @p st (a connection of the caller's thread).
	/// Called on the map thread with the state of one of this gateway's segments to publish.
	using OnContribution = std::function<void(const session::SegmentState &)>;

	/// Called on the map thread with this gateway's own calibrations of one device whenever
	/// they changed (none: the device has none now), after they were handed to the writer.
	using OnCalibrations = std::function<void(const session::CalibrationState &)>;

	/// Called on the map thread with one of this gateway's segments whose published state
	/// (a tombstone older than map.tombstone_days) is to leave the broker.
	using OnRetract = std::function<void(std::uint64_t segment)>;

	MapService(const ServiceConfig &cfg, store::Store &st, StoreWriter &writer,
		   OnVersion on_version, OnContribution on_contribution = {},
		   OnCalibrations on_calibrations = {}, OnRetract on_retract = {});
	~MapService();
	MapService(const MapService &) = delete;
	MapService &operator=(const MapService &) = delete;

	void start();
	void stop();

	// Any thread.
	void post_chunk(session::MapChunk &&c);
	void post_lost(std::uint64_t session);
	void post_end(std::uint64_t session);
	void post_revoke(const std::string &device);
	/// A device's residual hard iron as one session measured it: @p c.hard_iron is the whole
	/// offset under platform bias @p c.platform_bias (fitted from the field as the phone read
	/// it), @p c.observations how many observations constrained it, @p c.device the session's
	/// device. Posted before the session's post_end (a rejected session's too). @p obs are the
	/// session's map observations as the phone read them (no calibration applied; thinned):
	/// its contributions are recalibrated with the calibration the map
	/// keeps for the state (CrowdMap::recalibrate_session), so that a device's first session,
	/// which had none to apply, leaves a map without its hard iron.
	void post_calibration(std::uint64_t session, const DeviceCalibration &c,
			      std::vector<session::TimedObservation> obs = {});

	static constexpr std::size_t kMaxCalibrationsPerDevice = 4;
	/// Observations a calibration's average counts at most.
	static constexpr double kCalibrationMemory = 5000;
	/// Make sure the snapshot of @p version is in the store (recorded sessions need it).
	void post_keep_snapshot(std::uint64_t version);
	/// Another gateway's segment state (MapContribution).
	void post_remote(session::SegmentState &&st);
	/// Another gateway's calibrations of one device (DeviceCalibrations): replace what that
	/// gateway said of the device before, when @p st is a newer revision.
	void post_remote_calibrations(session::CalibrationState &&st);
	/// What the broker still holds of this gateway's own states (its retained messages, heard
	/// back after a reconnect): revision by segment, and by device.
	struct BrokerHolds {
		std::map<std::uint64_t, std::uint64_t> segments;
		std::map<std::string, std::uint64_t> calibrations;
	};
	/// After an MQTT reconnect: hand to on_contribution every own segment whose current state
	/// the broker does not hold (@p held), and to on_calibrations every own device's
	/// calibrations (or their "none") that it does not hold as last published. A broker that
	/// kept its retained messages gets only what changed while it was away; one that lost them
	/// gets everything.
	void post_republish(BrokerHolds held = {});

	/// The current map for new sessions (null while it has no cells) and its version.
	std::shared_ptr<const MagMap> current(std::uint32_t &version) const;

	struct Stats {
		std::uint64_t version;
		std::size_t cells;
		double total_weight;
		session::CrowdCounters counters;
		/// device calibrations the version publishes (own and other gateways', merged)
		std::size_t calibrations = 0;
		/// own states (segments and devices' calibrations) handed out again after
		/// reconnects, and those the broker still held and so were not
		std::uint64_t republished = 0, broker_held = 0;
		/// own tombstones taken off the broker (map.tombstone_days)
		std::uint64_t retracted = 0;
	};
	Stats stats() const;

      private:
	struct Lost {
		std::uint64_t session;
	};
	struct End {
		std::uint64_t session;
	};
	struct Revoke {
		std::string device;
	};
	struct Keep {
		std::uint64_t version;
	};
	struct Republish {
		BrokerHolds held;
	};
	struct Calibrate {
		std::uint64_t session;
		DeviceCalibration c;
		std::vector<session::TimedObservation> obs;
	};
	using Event =
		std::variant<session::MapChunk, Lost, End, Revoke, Keep, session::SegmentState,
			     Republish, Calibrate, session::CalibrationState>;

	void run();
	void handle(Event &e, std::uint64_t now);
	void commit_delta(std::uint64_t now, bool publish);
	void sync_counts(); ///< republished_, broker_held_, retracted_n_ into stats_
	/// Own tombstones that are past map.tombstone_days at @p now, ascending.
	std::vector<std::uint64_t> expired_tombstones(std::uint64_t now) const;
	/// Take the tombstones that expired since the last call off the broker.
	void retract_expired(std::uint64_t now);
	void calibrate(const Calibrate &c, std::uint64_t now);
	session::CalibrationState own_calibrations(const std::string &device,
						   std::uint64_t now) const;
	void store_calibrations(const std::string &device, std::uint64_t now);
	void remote_calibrations(session::CalibrationState &st, std::uint64_t now);
	std::shared_ptr<MagMap> snapshot() const;

	ServiceConfig cfg_;
	StoreWriter &writer_;
	OnVersion on_version_;
	OnContribution on_contribution_;
	OnCalibrations on_calibrations_;
	OnRetract on_retract_;
	/// own tombstones off the broker already (or never to be published again)
	std::set<std::uint64_t> retracted_;
	std::uint64_t retracted_n_ = 0;
	std::set<std::uint64_t> to_publish_; ///< own segments changed since the last publish
	/// a reconnect's republish is pending; what the broker holds of ours
	bool republish_ = false;
	BrokerHolds held_;
	std::uint64_t republished_ = 0, broker_held_ = 0;
	/// the revision of each own device's calibrations as last handed to on_calibrations
	std::map<std::string, std::uint64_t> cal_published_;
	session::CrowdMap map_;
	std::uint64_t version_ = 0;
	std::uint64_t published_changes_ = 0;
	/// own device calibrations, as stored
	std::vector<DeviceCalibration> cals_;
	/// other gateways' calibrations, by (origin gateway, device)
	std::map<std::pair<std::string, std::string>, session::CalibrationState> remote_;
	/// own devices whose calibrations were all removed (revoked) while this process ran: a
	/// reconnect republishes their "none", which an outage may have dropped
	std::set<std::string> emptied_;
	bool cals_changed_ = false; ///< since the last published version

	mutable std::mutex mu_;
	std::condition_variable cv_;
	std::deque<Event> queue_;
	bool stop_ = false;
	std::thread thread_;

	mutable std::mutex snap_mu_;
	std::shared_ptr<const MagMap> snap_;
	std::uint32_t snap_version_ = 0;
	Stats stats_{};
};

} // namespace lodestone::service
