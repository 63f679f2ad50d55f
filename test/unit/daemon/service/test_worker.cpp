// SPDX-License-Identifier: BSD-3-Clause
//
// The worker's bounded memory of a session's map observations (keep_thinned): at most the cap,
// and spread evenly over the whole session however long it runs.
#include <cstdint>
#include <vector>

#include "service/worker.hpp"
#include "../session/cmocka_cpp.hpp"

using namespace lodestone::service;

namespace
{

void test_kept_items_stay_under_the_cap_and_span_the_whole_stream(void **)
{
	for (const std::size_t total : {5u, 10u, 11u, 37u, 1000u, 4097u}) {
		std::vector<int> kept;
		std::uint64_t seen = 0, stride = 1;
		const std::size_t cap = 10;
		int next = 0;
		while (next < static_cast<int>(total)) { // in chunks of 3, as contributions come
			std::vector<int> chunk;
			for (int k = 0; k < 3 && next < static_cast<int>(total); k++) {
				chunk.push_back(next++);
			}
			keep_thinned(kept, chunk, seen, stride, cap);
		}
		assert_int_equal(seen, total);
		assert_true(kept.size() <= cap);
		// exactly the multiples of the stride offered so far: evenly spread, the first kept
		assert_int_equal(kept.size(), (total + stride - 1) / stride);
		for (std::size_t i = 0; i < kept.size(); i++) {
			assert_int_equal(kept[i], static_cast<int>(i * stride));
		}
		// and the stride is the smallest power of two that fits the cap
		assert_true(stride == 1 || (total + stride / 2 - 1) / (stride / 2) > cap);
	}
}

} // namespace

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_kept_items_stay_under_the_cap_and_span_the_whole_stream),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
