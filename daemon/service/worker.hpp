// SPDX-License-Identifier: BSD-3-Clause
//
// Worker: a filter thread. It owns a share of the sessions (assigned by the I/O thread, the
// least loaded worker first) and runs their SessionCores, so the filter work never blocks
// the I/O path. Each session's inputs arrive in its bounded ring; the worker serves sessions
// round-robin, at most `kBatch` inputs each per turn, so a phone that floods cannot delay the
// others (and its connection is paused by the I/O thread while its ring is full). Poses go
// back through one bounded ring per worker. Map contributions go to the MapService in chunks,
// recordings to the StoreWriter.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "service/config.hpp"
#include "service/map_service.hpp"
#include "service/session_state.hpp"
#include "service/spsc.hpp"
#include "service/store_writer.hpp"

namespace lodestone::service
{

class Worker
{
      public:
	static constexpr int kBatch = 64;
	/// @param io_wake eventfd of the I/O thread, written when output is ready
	Worker(int index, const ServiceConfig &cfg, MapService &map, StoreWriter &writer,
	       int io_wake);
	~Worker();
	Worker(const Worker &) = delete;
	Worker &operator=(const Worker &) = delete;

	void start();
	void stop();

	// I/O thread
	void add(std::shared_ptr<Session> s);
	void wake();
	bool pop_out(OutSlot &o)
	{
		return out_.pop(o);
	}
	std::size_t load() const noexcept
	{
		return load_.load();
	}
	/// CPU time this thread used [s].
	double cpu_s() const noexcept;

      private:
	void run();
	bool serve(Session &s);
	void process(Session &s, const InputSlot &in);
	void create_core(Session &s);
	void flush_chunk(Session &s);
	void flush_recording(Session &s, bool force);
	void finish(Session &s);
	void calibrate(Session &s);
	void put_out(const OutSlot &o, Session &s);
	void record(Session &s, const ls_envelope &env);

	SpscRing<OutSlot> out_; // (cache-line aligned: first, the least padding)
	ServiceConfig cfg_;
	MapService &map_;
	StoreWriter &writer_;
	std::mutex add_mu_;
	std::vector<std::shared_ptr<Session>> added_;
	std::vector<std::shared_ptr<Session>> sessions_;
	std::atomic<std::size_t> load_{0};
	std::atomic<long long> cpu_ns_{0};
	std::thread thread_;
	std::string config_text_;
	int io_wake_;
	int efd_ = -1;
	std::atomic<bool> stop_{false};
};

} // namespace lodestone::service
