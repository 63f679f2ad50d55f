// SPDX-License-Identifier: BSD-3-Clause
//
// MapService: the crowd-sourced map's thread. It owns the CrowdMap (session/crowd_map.hpp),
// takes contribution chunks and session events from the workers, writes every change to the
// store (one delta per batch, with the map version it makes), publishes a new map version —
// an immutable MagMap the workers hand to sessions — at most every `map.publish_s`, and
// decays the map every `map.decay_every_s`.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <variant>

#include "core/magmap.hpp"
#include "service/config.hpp"
#include "service/store_writer.hpp"
#include "session/crowd_map.hpp"

namespace lodestone::service
{

class MapService
{
      public:
	/// Called on the map thread after a new version was committed to the writer.
	using OnVersion =
		std::function<void(std::uint64_t version, std::size_t cells, double total_weight)>;

	/// Loads the stored map through @p st (a connection of the caller's thread).
	MapService(const ServiceConfig &cfg, store::Store &st, StoreWriter &writer,
		   OnVersion on_version);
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
	/// Make sure the snapshot of @p version is in the store (recorded sessions need it).
	void post_keep_snapshot(std::uint64_t version);

	/// The current map for new sessions (null while it has no cells) and its version.
	std::shared_ptr<const MagMap> current(std::uint32_t &version) const;

	struct Stats {
		std::uint64_t version;
		std::size_t cells;
		double total_weight;
		session::CrowdCounters counters;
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
	using Event = std::variant<session::MapChunk, Lost, End, Revoke, Keep>;

	void run();
	void handle(Event &e, std::uint64_t now);
	void commit_delta(std::uint64_t now, bool publish);

	ServiceConfig cfg_;
	StoreWriter &writer_;
	OnVersion on_version_;
	session::CrowdMap map_;
	std::uint64_t version_ = 0;
	std::uint64_t published_changes_ = 0;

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
