// SPDX-License-Identifier: BSD-3-Clause
//
// SpscRing: a bounded single-producer single-consumer queue (Lamport's ring with C++11
// acquire/release atomics). Capacity is fixed at construction (rounded up to a power of two);
// push() fails when full — the caller decides whether that is backpressure or a drop.
#pragma once

#include <atomic>
#include <cstddef>
#include <vector>

namespace lodestone::service
{

// The indices sit on cache lines of their own (no false sharing between the two threads); the
// padding that costs is intended.
template <class T> class SpscRing // NOLINT(clang-analyzer-optin.performance.Padding)
{
      public:
	explicit SpscRing(std::size_t capacity)
	{
		std::size_t n = 2;
		while (n < capacity) {
			n <<= 1;
		}
		buf_.resize(n);
		mask_ = n - 1;
	}

	/// Producer only. @return false when full
	bool push(const T &v)
	{
		const std::size_t h = head_.load(std::memory_order_relaxed);
		if (h - tail_.load(std::memory_order_acquire) > mask_) {
			return false;
		}
		buf_[h & mask_] = v;
		head_.store(h + 1, std::memory_order_release);
		return true;
	}
	/// Consumer only. @return false when empty
	bool pop(T &out)
	{
		const std::size_t t = tail_.load(std::memory_order_relaxed);
		if (t == head_.load(std::memory_order_acquire)) {
			return false;
		}
		out = buf_[t & mask_];
		tail_.store(t + 1, std::memory_order_release);
		return true;
	}
	/// Either side; a snapshot.
	std::size_t size() const
	{
		return head_.load(std::memory_order_acquire) -
		       tail_.load(std::memory_order_acquire);
	}
	std::size_t capacity() const
	{
		return mask_ + 1;
	}

      private:
	std::vector<T> buf_;
	std::size_t mask_ = 0;
	alignas(64) std::atomic<std::size_t> head_{0};
	alignas(64) std::atomic<std::size_t> tail_{0};
};

} // namespace lodestone::service
