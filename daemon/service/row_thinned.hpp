// SPDX-License-Identifier: BSD-3-Clause
//
// RowThinned: a bounded memory of a stream whose items fall into rows (for a session's device
// calibration: one map chunk's observations in one cell, which is what the map later replaces
// row by row). It keeps at most `cap` items, evenly thinned within each row, and always a row's
// first item: every row the stream touched keeps at least one item as long as the rows number
// fewer than `cap`. (Thinning the whole stream evenly instead loses the rows a walk passed
// through quickly: at a stride of k a row of one observation is missed k − 1 times in k.)
//
// Rows are told apart by a key within a group (the worker's current chunk); forget_rows() ends
// the group, so that only the current group's rows are counted in memory. Items of rows that
// come when the cap is full of first items are dropped and counted.
#pragma once

#include <cstddef>
#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

namespace lodestone::service
{

template <class T, class Key> class RowThinned
{
      public:
	explicit RowThinned(std::size_t cap) : cap_(cap < 1 ? 1 : cap)
	{
	}

	/// Offer the next item of row @p row (made by @p make only if it is kept).
	template <class Make> void offer(const Key &row, Make make)
	{
		offered_++;
		const std::uint64_t n = seen_[row]++;
		if (n % stride_ != 0) {
			return;
		}
		while (items_.size() >= cap_ && firsts_ < items_.size()) {
			thin();
		}
		if (items_.size() >= cap_) {
			rows_dropped_ += n == 0 ? 1 : 0;
			return; // every kept item is the first of its row
		}
		if (n % stride_ != 0) {
			return; // not on the new stride
		}
		items_.push_back(make());
		index_.push_back(n);
		firsts_ += n == 0 ? 1 : 0;
	}
	void offer(const Key &row, const T &item)
	{
		offer(row, [&] { return item; });
	}
	/// The current group of rows is over: its keys are forgotten (a later item with one of
	/// them starts a new row).
	void forget_rows()
	{
		seen_.clear();
	}

	const std::vector<T> &items() const
	{
		return items_;
	}
	std::vector<T> &items()
	{
		return items_;
	}
	/// Row index (0: the row's first) of each kept item.
	const std::vector<std::uint64_t> &indices() const
	{
		return index_;
	}
	std::uint64_t offered() const
	{
		return offered_;
	}
	/// Every stride-th item of a row is kept (a power of two).
	std::uint64_t stride() const
	{
		return stride_;
	}
	/// Rows none of whose items could be kept.
	std::uint64_t rows_dropped() const
	{
		return rows_dropped_;
	}

	void clear()
	{
		items_.clear();
		index_.clear();
		seen_.clear();
		stride_ = 1;
		offered_ = rows_dropped_ = 0;
		firsts_ = 0;
	}

      private:
	// Double the stride and keep the items on it; a row's first item (index 0) always is.
	void thin()
	{
		stride_ *= 2;
		std::size_t j = 0;
		for (std::size_t i = 0; i < items_.size(); i++) {
			if (index_[i] % stride_ == 0) {
				if (j != i) {
					items_[j] = std::move(items_[i]);
					index_[j] = index_[i];
				}
				j++;
			}
		}
		items_.resize(j);
		index_.resize(j);
	}

	std::size_t cap_;
	std::vector<T> items_;
	std::vector<std::uint64_t> index_;
	std::unordered_map<Key, std::uint64_t> seen_;
	std::uint64_t stride_ = 1, offered_ = 0, rows_dropped_ = 0;
	std::size_t firsts_ = 0;
};

} // namespace lodestone::service
