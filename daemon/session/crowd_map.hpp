// SPDX-License-Identifier: BSD-3-Clause
//
// CrowdMap: the shared magnetic map built from every converged session (paper §IV Steps 1-4,
// §V-A2), kept as the sum of its contributions so that any of them can be taken out again.
//
// Contributions. A session's map observations (Estimator::take_contributions) arrive in chunks
// of about half a second, aggregated per finest cell. They go into the session's current
// *segment* (a new one every `segment_s` of session time); the store keeps one row per
// (segment, cell) — the contributions that built the map — and every map cell is exactly the
// sum of its rows.
//
// Trust. Every observation is weighted by its device's weight (new devices start at
// `new_device_weight`), and one session adds at most `session_cell_cap` of weight to a cell
// (standing still in one spot does not outvote everyone else). A session is compared, cell by
// cell, with what *other* sessions put there; the weighted circular mean of the residuals is
// its bias, taken over the residuals within `change_deg` (the others are cells that changed,
// or a wholly wrong view). A session is inconsistent when more than half of its compared
// observations disagree by more than `change_deg`, or its bias exceeds `inconsistent_deg` (a
// phone with a bad magnetometer calibration, a heading that locked on wrong): it is rolled
// back completely, its device's weight falls by `penalty`, and its further chunks are ignored.
// A session is consistent when its bias is below `consistent_deg` and under 30 % of its
// observations disagree; one that ends consistent raises its device's weight by `reward`. A session whose estimator collapsed (status lost)
// loses its last `lost_rollback_segments` segments. A device can be revoked: all its
// contributions leave the map.
//
// Healing. Old contributions decay (decay(): every row and cell times a factor, rows below
// `prune_n` dropped), so a rearranged room heals; faster where it is visible: when a consistent
// session disagrees by more than `change_deg` with other sessions' contributions to a cell,
// those contributions are multiplied by `change_decay`. (A room where more than half of what a walk sees changed
// at once rejects new sessions until decay has aged the old map out.)
//
// Rollback is exact: a cell is recomputed as the sum of its remaining rows.
//
// Recalibration. A session whose device calibration was fitted as it ended contributed its
// field with the hard iron in it (a device's first session has none to apply):
// recalibrate_session() replaces the field statistics of its rows with those of its corrected
// observations, keeping each row's weight, and judges the session again from them: its bias
// and disagreement in the cells it was compared in, against what the others hold there now,
// are what session_end() rewards (a phone whose hard iron made its first session look biased
// earns trust once the calibration takes it out). A session already rejected stays rejected,
// and one that the corrected rows would reject loses its reward, not its rows.
//
// Other gateways. A building's gateways share one map: each publishes the whole current state
// of every segment its own sessions changed (export_segment(): the weighted, capped rows as
// they are here, or a tombstone once rolled back), and applies the others' (put_remote()) as
// remote segments: rows like any other, which local sessions are compared with, decayed and
// pruned the same, but judged, weighted, rolled back and revoked only by the gateway they came
// from (its later states replace them; a rollback there is a tombstone here). Healing
// (change_decay) touches only a gateway's own rows, which then travel as new states. A segment
// holds at most `segment_max_cells` cells, so that one state fits one message.
//
// Pure: no I/O, no clock (times are arguments). Not thread-safe: one owner (the map thread).
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include "core/magmap.hpp"

namespace lodestone::session
{

/// Weighted sums of observations in one finest cell (the additive statistics of MagCell, plus
/// the weight per device-heading sector so that sectors stay exact under rollback).
struct CellSums {
	double n = 0, c = 0, s = 0, mag = 0, mag2 = 0, inc = 0, inc2 = 0;
	double sector[8] = {};
	void add(const CellSums &o, double f = 1.0) noexcept;
	void scale(double f) noexcept;
	std::uint8_t sector_bits() const noexcept;
};

using CellKey = std::int64_t;
CellKey cell_key(std::int32_t ix, std::int32_t iy) noexcept;
/// The decay a segment state of revision @p revision_us (its origin's clock [µs]) has had by
/// @p now_us at a half-life of @p half_life_days: 2^(−age / half-life), 1 for a revision not
/// older than now. A gateway takes another's state in with it; the web console draws it so.
double segment_decay(std::uint64_t revision_us, std::uint64_t now_us, double half_life_days);
/// The key of the cell of @p cell_m holding (x, y); false (and @p k untouched) where the
/// position is not finite or lies beyond ±1e6 m.
bool cell_of(double x, double y, double cell_m, CellKey &k) noexcept;
std::int32_t key_ix(CellKey k) noexcept;
std::int32_t key_iy(CellKey k) noexcept;

/// Aggregates a session's observations per finest cell (the worker's side of a chunk).
class ChunkBuilder
{
      public:
	explicit ChunkBuilder(double cell_m) : cell_m_(cell_m)
	{
	}
	/// @p t session time of the observation [s]
	void add(const MagObservation &o, double t);
	bool empty() const noexcept
	{
		return cells_.empty();
	}
	double t_start() const noexcept
	{
		return t_start_;
	}
	std::size_t samples() const noexcept
	{
		return samples_;
	}
	std::vector<std::pair<CellKey, CellSums>> take();

      private:
	double cell_m_;
	double t_start_ = 0;
	std::size_t samples_ = 0;
	std::vector<std::pair<CellKey, CellSums>> cells_;
};

struct MapChunk {
	std::uint64_t session = 0;
	std::string device;
	double device_weight = -1; ///< the store's weight for the device, < 0 if new
	double t_start = 0;        ///< session time of its first observation [s]
	std::uint32_t seq = 0;     ///< per session, from 1
	std::vector<std::pair<CellKey, CellSums>> cells;
};

struct CrowdMapParams {
	double cell_m = 0.30;
	int levels = 4;
	double new_device_weight = 0.5;
	double max_device_weight = 1.0;
	double min_device_weight = 0.02;
	double reward = 0.1;   ///< added to a device's weight per consistent session
	double penalty = 0.25; ///< its weight is multiplied by this per inconsistent session
	double session_cell_cap = 30;
	double segment_s = 15;
	int lost_rollback_segments = 2;
	double compare_min_n = 5; ///< others' weight in a cell for it to be a reference
	double compare_max_sigma_deg = 35;
	double min_compare = 50; ///< compared observations before a session is judged
	int min_compare_cells = 3;
	double inconsistent_deg = 25;
	double consistent_deg = 10;
	double change_deg = 45;
	double change_decay = 0.5;
	double prune_n = 1e-3;
	std::size_t segment_max_cells = 256; ///< one MapContribution's capacity
};

struct CrowdCounters {
	std::uint64_t chunks = 0, chunks_ignored = 0, observations = 0, capped = 0;
	std::uint64_t sessions_inconsistent = 0, sessions_consistent = 0, lost_rollbacks = 0;
	std::uint64_t segments_rolled_back = 0, devices_revoked = 0, cells_healed = 0;
	std::uint64_t decays = 0;
	std::uint64_t remote_applied = 0, remote_stale = 0, remote_rejected = 0;
	std::uint64_t rows_recalibrated = 0;
};

/// A map observation with the session time of the chunk it went into (Worker: the pose time
/// when the estimator handed it over, the time ChunkBuilder::add was given).
struct TimedObservation {
	double t = 0;
	MagObservation o;
};

/// What recalibrate_session() changed.
struct Recalibration {
	std::size_t rows = 0;         ///< (segment, cell) rows whose statistics were replaced
	std::size_t rows_held = 0;    ///< the session's rows in the map (rows: those it reached)
	std::size_t observations = 0; ///< observations that landed in one of them
	double mean_change_rad = 0;   ///< weighted mean |direction change| of those rows
	/// The session judged again (false: nothing to compare with): its bias against the
	/// others and the share of its compared observations that disagree, before and after.
	bool rejudged = false;
	double bias_before_rad = 0, bias_after_rad = 0;
	double disagree_before = 0, disagree_after = 0;
	bool consistent_before = false, consistent_after = false;
};

/// One segment's whole state as the gateway it belongs to publishes it (MapContribution).
struct SegmentState {
	std::string gateway;        ///< the origin (empty: this gateway, before publishing)
	std::uint64_t segment = 0;  ///< the origin's segment id
	std::uint64_t session = 0;  ///< the origin's session id
	std::string device;         ///< the origin's device id
	int state = 0;              ///< 0 open, 1 closed, 2 rolled back (no cells)
	std::uint64_t revision = 0; ///< strictly increasing per segment (origin's clock [us])
	double weight = 0;
	std::vector<std::pair<CellKey, CellSums>> cells; ///< sorted by key
};

/// What changed since the last take_delta(), in absolute values (for the store).
struct MapDelta {
	struct Row {
		std::uint64_t segment;
		CellKey key;
		bool erase;
		CellSums sums;
	};
	struct Cell {
		CellKey key;
		bool erase;
		CellSums sums;
		std::uint32_t sessions;
	};
	struct Segment {
		std::uint64_t id, session;
		std::string device;
		int state; ///< 0 open, 1 closed, 2 rolled back
		std::uint32_t last_chunk;
		double weight;
		std::uint64_t created_us, updated_us;
		std::string origin;               ///< empty for this gateway's own segments
		std::uint64_t origin_segment = 0; ///< remote: the origin's id
		std::uint64_t origin_session = 0; ///< remote: the origin's session id
		std::uint64_t revision = 0;       ///< remote: the origin's revision applied
	};
	struct Device {
		std::string id;
		double weight;
	};
	double decay = 1.0; ///< applied to every row and cell before the rows below
	double prune_n = 0;
	std::vector<Row> rows;
	std::vector<Cell> cells;
	std::vector<Segment> segments;
	std::vector<Device> devices;
	bool empty() const noexcept
	{
		return decay == 1.0 && rows.empty() && cells.empty() && segments.empty() &&
		       devices.empty();
	}
};

class CrowdMap
{
      public:
	explicit CrowdMap(const CrowdMapParams &p = {});

	enum ChunkVerdict {
		chunk_applied,
		chunk_ignored,        ///< session already judged inconsistent, or empty chunk
		session_inconsistent, ///< this chunk tipped it: all its contributions rolled back
	};
	ChunkVerdict add_chunk(const MapChunk &ch, std::uint64_t now_us);

	/// The session's estimator collapsed: roll back its recent segments.
	void session_lost(std::uint64_t session, std::uint64_t now_us);
	/// The session is over: judge it (device weight), close its segment.
	void session_end(std::uint64_t session, std::uint64_t now_us);
	/// Replace the field statistics of a live session's contributions with those of @p obs,
	/// the same observations corrected (a device calibration fitted as the session ended:
	/// its first session's observations went in with the hard iron still in them). Each
	/// observation goes to the segment its time falls in (segments rolled back stay rolled
	/// back) and to its cell's row; a row keeps its weight n and its heading sectors (device
	/// weight, cap, decay and healing stay as applied) and takes the corrected observations'
	/// mean direction vector, magnitude and inclination. A row none of @p obs fall in (a
	/// thinned list) keeps what it had. The session is then judged again from its rows
	/// (the file comment).
	Recalibration recalibrate_session(std::uint64_t session,
					  const std::vector<TimedObservation> &obs,
					  std::uint64_t now_us);
	/// Take every contribution of @p device out of the map.
	void revoke_device(const std::string &device, std::uint64_t now_us);
	/// Age everything by @p factor in (0, 1].
	void decay(double factor);

	/// Build the lookup map (MagMap) of the current sums. Empty map: no cells.
	MagMap snapshot() const;
	std::size_t cells() const noexcept
	{
		return cells_.size();
	}
	double total_weight() const noexcept;
	/// Changes since construction (a new map version is due when this moved).
	std::uint64_t changes() const noexcept
	{
		return changes_;
	}
	double device_weight(const std::string &device) const;
	const CrowdCounters &counters() const noexcept
	{
		return c_;
	}
	const CrowdMapParams &params() const noexcept
	{
		return p_;
	}

	MapDelta take_delta();

	/// The current state of this gateway's own segment @p id (false: unknown or remote).
	bool export_segment(std::uint64_t id, SegmentState &out) const;
	/// Ids of this gateway's own segments (rolled back ones included), ascending.
	std::vector<std::uint64_t> own_segments() const;
	/// Ids of this gateway's own rolled-back segments (tombstones) last changed before
	/// @p cutoff_us, ascending.
	std::vector<std::uint64_t> own_tombstones_before(std::uint64_t cutoff_us) const;
	enum RemoteVerdict {
		remote_applied,
		remote_stale,    ///< not newer than what is here already
		remote_rejected, ///< malformed (no gateway, bad state, too many cells, not finite)
	};
	/// Apply another gateway's segment state, its sums times @p factor (the decay since it
	/// was taken, in (0, 1]).
	RemoteVerdict put_remote(const SegmentState &st, double factor, std::uint64_t now_us);

	// Startup: put stored rows back (segments first). Stored open segments are closed.
	void load_segment(std::uint64_t id, std::uint64_t session, const std::string &device,
			  int state, std::uint32_t last_chunk, std::uint64_t created_us,
			  std::uint64_t updated_us = 0);
	/// After load_segment(): the segment is another gateway's (its stored state is kept).
	void load_remote(std::uint64_t id, const std::string &origin, std::uint64_t origin_segment,
			 std::uint64_t origin_session, std::uint64_t revision, int state);
	void load_row(std::uint64_t segment, CellKey key, const CellSums &sums);
	void load_device(const std::string &device, double weight);

	/// Bias of a live session so far [rad] and the observations it rests on.
	bool session_bias(std::uint64_t session, double &bias_rad, double &n) const;
	/// A live session judged inconsistent (its contributions rolled back).
	bool session_rejected(std::uint64_t session) const;

      private:
	struct Entry {
		std::uint64_t segment;
		CellSums sums;
	};
	struct Segment {
		std::uint64_t session;
		std::string device;
		int state;
		std::uint32_t last_chunk;
		double t_start;
		double weight;
		std::uint64_t created_us, updated_us;
		std::vector<CellKey> keys;
		std::string origin; ///< empty: this gateway's own
		std::uint64_t origin_segment = 0, origin_session = 0, revision = 0;
	};
	struct Session {
		std::string device;
		double C = 0, S = 0, N = 0; ///< residuals within change_deg (agreeing)
		double Nd = 0;              ///< residuals beyond change_deg (disagreeing)
		std::unordered_set<CellKey> compared;
		bool bad = false;
		std::vector<std::uint64_t> segments;
	};

	void rollback_segment(std::uint64_t seg, std::uint64_t now_us);
	void touch(std::uint64_t seg, Segment &g, std::uint64_t now_us);
	void recompute_cell(CellKey k);
	CellSums session_sum(CellKey k, std::uint64_t session) const;
	bool consistent(const Session &ss) const;
	bool rejudge(std::uint64_t session, Session &ss, Recalibration &out) const;
	double weight_of(const std::string &device, double hint);
	void set_weight(const std::string &device, double w);
	std::uint32_t cell_sessions(CellKey k) const;

	CrowdMapParams p_;
	std::unordered_map<CellKey, std::vector<Entry>> entries_;
	std::unordered_map<CellKey, CellSums> cells_;
	std::unordered_map<std::uint64_t, Segment> segs_;
	std::unordered_map<std::uint64_t, Session> sessions_;
	std::unordered_map<std::string, double> weights_;
	std::uint64_t next_segment_ = 1;
	// remote segments: (origin, origin's id) -> local id; (origin, origin's session) -> the
	// local stand-in session id (from kRemoteSession up, never a local session's)
	std::map<std::pair<std::string, std::uint64_t>, std::uint64_t> remote_segs_;
	std::map<std::pair<std::string, std::uint64_t>, std::uint64_t> remote_sessions_;
	std::uint64_t next_remote_session_;
	std::uint64_t changes_ = 0;
	CrowdCounters c_;

	std::set<std::pair<std::uint64_t, CellKey>> dirty_rows_;
	std::set<CellKey> dirty_cells_;
	std::set<std::uint64_t> dirty_segs_;
	std::set<std::string> dirty_devs_;
	double pending_decay_ = 1.0;
};

} // namespace lodestone::session
