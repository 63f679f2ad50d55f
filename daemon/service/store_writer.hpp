// SPDX-License-Identifier: BSD-3-Clause
//
// StoreWriter: the daemon's one writing connection to the store, on its own thread. Other
// threads post operations; every `flush_ms` the writer runs all queued operations in one
// transaction (each inside its own savepoint, so a failing operation is undone alone and
// logged). A kill -9 loses at most the operations of the last flush interval.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "store/store.hpp"

namespace lodestone::service
{

class StoreWriter
{
      public:
	using Op = std::function<void(store::Store &)>;

	/// Opens its own connection to @p path. @throws store::StoreError
	StoreWriter(const std::string &path, int flush_ms, bool sync_full);
	~StoreWriter();
	StoreWriter(const StoreWriter &) = delete;
	StoreWriter &operator=(const StoreWriter &) = delete;

	void start();
	/// Any thread. Operations run in posting order.
	void post(Op op);
	/// Run everything queued, commit, stop the thread.
	void stop();

	std::uint64_t commits() const noexcept
	{
		return commits_;
	}
	std::uint64_t failures() const noexcept
	{
		return failures_;
	}

      private:
	void run();
	void flush(std::deque<Op> &batch);

	store::Store store_;
	int flush_ms_;
	std::mutex mu_;
	std::condition_variable cv_;
	std::deque<Op> queue_;
	bool stop_ = false;
	std::thread thread_;
	std::uint64_t commits_ = 0, failures_ = 0;
};

} // namespace lodestone::service
