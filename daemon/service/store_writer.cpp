// SPDX-License-Identifier: BSD-3-Clause
#include "service/store_writer.hpp"

#include <chrono>
#include <sqlite3.h>

#include "service/log.hpp"

namespace lodestone::service
{

StoreWriter::StoreWriter(const std::string &path, int flush_ms, bool sync_full)
    : store_(path, store::Store::Mode::create, sync_full), flush_ms_(flush_ms)
{
}

StoreWriter::~StoreWriter()
{
	stop();
}

void StoreWriter::start()
{
	thread_ = std::thread([this] { run(); });
}

void StoreWriter::post(Op op)
{
	std::lock_guard<std::mutex> lk(mu_);
	queue_.push_back(std::move(op));
	if (queue_.size() >= 4096) {
		cv_.notify_one();
	}
}

void StoreWriter::stop()
{
	{
		std::lock_guard<std::mutex> lk(mu_);
		stop_ = true;
	}
	cv_.notify_one();
	if (thread_.joinable()) {
		thread_.join();
	}
	std::deque<Op> rest;
	{
		std::lock_guard<std::mutex> lk(mu_);
		rest.swap(queue_);
	}
	if (!rest.empty()) {
		flush(rest);
	}
}

void StoreWriter::flush(std::deque<Op> &batch)
{
	sqlite3 *db = store_.db();
	for (int attempt = 0;; attempt++) {
		try {
			store_.begin();
			break;
		} catch (const store::StoreError &e) {
			if (attempt >= 20) {
				log(Level::error, "store: cannot begin a transaction: %s",
				    e.what());
				failures_ += batch.size();
				batch.clear();
				return;
			}
			std::this_thread::sleep_for(std::chrono::milliseconds(50));
		}
	}
	for (auto &op : batch) {
		sqlite3_exec(db, "SAVEPOINT op", nullptr, nullptr, nullptr);
		try {
			op(store_);
			sqlite3_exec(db, "RELEASE op", nullptr, nullptr, nullptr);
		} catch (const std::exception &e) {
			sqlite3_exec(db, "ROLLBACK TO op", nullptr, nullptr, nullptr);
			sqlite3_exec(db, "RELEASE op", nullptr, nullptr, nullptr);
			failures_++;
			log(Level::error, "store: operation failed (undone): %s", e.what());
		}
	}
	try {
		store_.commit();
		commits_++;
	} catch (const store::StoreError &e) {
		store_.rollback();
		failures_ += batch.size();
		log(Level::error, "store: commit failed: %s", e.what());
	}
	batch.clear();
}

void StoreWriter::run()
{
	std::deque<Op> batch;
	std::unique_lock<std::mutex> lk(mu_);
	for (;;) {
		cv_.wait_for(lk, std::chrono::milliseconds(flush_ms_),
			     [&] { return stop_ || queue_.size() >= 4096; });
		batch.swap(queue_);
		const bool stopping = stop_;
		lk.unlock();
		if (!batch.empty()) {
			flush(batch);
		}
		lk.lock();
		if (stopping && queue_.empty()) {
			return;
		}
	}
}

} // namespace lodestone::service
