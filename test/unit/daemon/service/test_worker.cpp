// SPDX-License-Identifier: BSD-3-Clause
//
// The worker's bounded memory of a session's map observations (RowThinned): at most the cap,
// every row the stream touched keeps its first item and its items evenly thinned, and the
// stride is the smallest that fits.
#include <cstdint>
#include <map>
#include <utility>
#include <vector>

#include "service/row_thinned.hpp"
#include "../session/cmocka_cpp.hpp"

using namespace lodestone::service;

namespace
{

struct Item {
	int group = 0, row = 0;
	std::uint64_t index = 0; // within its row
};

// A walk: groups (chunks) of rows (cells) of very different lengths, interleaved the way a
// phone passes cells: mostly one or two items, now and then a long one (turning in place).
std::vector<Item> stream(int groups, std::uint32_t seed)
{
	std::vector<Item> out;
	for (int g = 0; g < groups; g++) {
		std::map<int, std::uint64_t> n;
		for (int k = 0; k < 40; k++) {
			seed = seed * 1664525u + 1013904223u; // Numerical Recipes LCG
			const int row = static_cast<int>((seed >> 8) % 12);
			const int len = (seed >> 20) % 16 == 0
						? 200
						: 1 + static_cast<int>((seed >> 24) % 2);
			for (int i = 0; i < len; i++) {
				out.push_back({g, row, n[row]++});
			}
		}
	}
	return out;
}

void offer_all(RowThinned<Item, int> &t, const std::vector<Item> &in)
{
	int group = in.empty() ? 0 : in.front().group;
	for (const Item &x : in) {
		if (x.group != group) {
			t.forget_rows();
			group = x.group;
		}
		t.offer(x.row, x);
	}
}

void test_every_row_keeps_its_first_item_and_an_even_share(void **)
{
	for (const int groups : {1, 3, 10, 40}) {
		for (const std::size_t cap : {600u, 2000u, 100000u}) {
			const std::vector<Item> in =
				stream(groups, 7u + static_cast<std::uint32_t>(groups));
			std::map<std::pair<int, int>, std::uint64_t> len; // items offered per row
			for (const Item &x : in) {
				len[{x.group, x.row}]++;
			}
			assert_true(len.size() <
				    cap); // this test's rows all fit (see the next test)
			RowThinned<Item, int> t(cap);
			offer_all(t, in);
			assert_int_equal(t.offered(), in.size());
			assert_int_equal(t.rows_dropped(), 0);
			assert_true(t.items().size() <= cap);
			const std::uint64_t s = t.stride();
			// per row exactly its items 0, s, 2s, ...: the first, then evenly spread
			std::map<std::pair<int, int>, std::vector<std::uint64_t>> kept;
			for (std::size_t i = 0; i < t.items().size(); i++) {
				const Item &x = t.items()[i];
				assert_int_equal(t.indices()[i], x.index);
				kept[{x.group, x.row}].push_back(x.index);
			}
			assert_int_equal(kept.size(), len.size());
			std::size_t finer = 0;
			for (const auto &[row, n] : len) {
				const auto &v = kept.at(row);
				assert_int_equal(v.size(), (n + s - 1) / s);
				for (std::size_t j = 0; j < v.size(); j++) {
					assert_int_equal(v[j], j * s);
				}
				finer += (n + s / 2 - 1) / (s / 2 == 0 ? 1 : s / 2);
			}
			// the smallest power-of-two stride that fits the cap
			assert_true(s == 1 || finer > cap);
			assert_true(cap < in.size() ? s > 1 : s == 1);
		}
	}
}

void test_rows_past_the_cap_are_counted_and_the_first_ones_stay(void **)
{
	RowThinned<Item, int> t(5);
	for (int r = 0; r < 4; r++) { // one long row among short ones
		t.offer(r, Item{0, r, 0});
	}
	for (std::uint64_t i = 1; i < 50; i++) {
		t.offer(0, Item{0, 0, i});
	}
	assert_int_equal(t.items().size(), 5); // the four firsts and one of row 0's others
	for (int r = 4; r < 12; r++) {
		t.offer(r, Item{0, r, 0});
	}
	// the long row gave up its other item for row 4; the rows after it find the cap full
	// of first items
	assert_int_equal(t.items().size(), 5);
	for (int r = 0; r < 5; r++) {
		assert_int_equal(t.items()[static_cast<std::size_t>(r)].row, r);
		assert_int_equal(t.items()[static_cast<std::size_t>(r)].index, 0);
	}
	assert_int_equal(t.rows_dropped(), 7);
	assert_int_equal(t.offered(), 4 + 49 + 8);
	t.clear();
	assert_int_equal(t.items().size(), 0);
	assert_int_equal(t.stride(), 1);
	t.offer(0, Item{});
	assert_int_equal(t.items().size(), 1);
}

} // namespace

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_every_row_keeps_its_first_item_and_an_even_share),
		cmocka_unit_test(test_rows_past_the_cap_are_counted_and_the_first_ones_stay),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
