// SPDX-License-Identifier: BSD-3-Clause
//
// ContentBook: the version rule (compare-and-set per anchor), permissions, and the
// last-writer-wins merge between gateways (every order of the same updates converges).
#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "session/content_book.hpp"
#include "cmocka_cpp.hpp"

using lodestone::session::ContentBook;
using lodestone::session::Role;

namespace
{

lodestone_v1_ContentAnchor anchor(const char *id, float x, std::uint32_t version,
				  bool deleted = false)
{
	lodestone_v1_ContentAnchor a{};
	std::strncpy(a.id, id, sizeof(a.id) - 1);
	a.has_pose = true;
	a.pose.has_position = a.pose.has_orientation = true;
	a.pose.position.x = x;
	a.pose.orientation.w = 1.5f; // not normalized: the book normalizes
	a.version = version;
	a.deleted = deleted;
	return a;
}

void test_create_then_edit_from_the_current_version(void **)
{
	ContentBook b;
	auto r = b.edit(anchor("a", 1, 0), "phone-1", Role::phone, 100, "x");
	assert_int_equal(r.code, ContentBook::accepted);
	assert_int_equal(r.state.version, 1);
	assert_string_equal(r.state.owner, "phone-1");
	assert_float_equal(r.state.pose.orientation.w, 1.0f, 1e-6f);
	r = b.edit(anchor("a", 2, 1), "phone-1", Role::phone, 200, "x");
	assert_int_equal(r.code, ContentBook::accepted);
	assert_int_equal(r.state.version, 2);
	assert_int_equal(r.state.updated_us, 200);
	assert_float_equal(r.state.pose.position.x, 2.0f, 0);
}

void test_of_two_edits_from_one_version_the_second_is_a_conflict(void **)
{
	ContentBook b;
	(void)b.edit(anchor("a", 1, 0), "p", Role::phone, 1, "");
	assert_int_equal(b.edit(anchor("a", 2, 1), "p", Role::phone, 2, "").code,
			 ContentBook::accepted);
	const auto r = b.edit(anchor("a", 3, 1), "p", Role::phone, 3, "");
	assert_int_equal(r.code, ContentBook::conflict);
	assert_int_equal(r.state.version, 2); // the editor gets the state to rebase on
	assert_float_equal(r.state.pose.position.x, 2.0f, 0);
	assert_int_equal(b.counters().conflicts, 1);
	// creating an id that exists is a conflict too
	assert_int_equal(b.edit(anchor("a", 9, 0), "q", Role::admin, 4, "").code,
			 ContentBook::conflict);
}

void test_phones_edit_only_their_own_anchors(void **)
{
	ContentBook b;
	(void)b.edit(anchor("a", 1, 0), "owner", Role::phone, 1, "");
	assert_int_equal(b.edit(anchor("a", 2, 1), "other", Role::phone, 2, "").code,
			 ContentBook::permission);
	assert_int_equal(b.edit(anchor("a", 2, 1), "web", Role::console, 3, "").code,
			 ContentBook::accepted);
	assert_int_equal(b.edit(anchor("a", 2, 2, true), "root", Role::admin, 4, "").code,
			 ContentBook::accepted);
	assert_true(b.find("a")->deleted);
	assert_string_equal(b.find("a")->owner, "owner"); // editing does not take ownership
	// a tombstone is revived by an edit from its version
	const auto r = b.edit(anchor("a", 5, 3), "owner", Role::phone, 5, "");
	assert_int_equal(r.code, ContentBook::accepted);
	assert_false(r.state.deleted);
}

void test_bad_requests_are_refused(void **)
{
	ContentBook b(2);
	auto nan = anchor("n", NAN, 0);
	assert_int_equal(b.edit(nan, "p", Role::phone, 1, "").code, ContentBook::invalid);
	auto zero_q = anchor("z", 1, 0);
	zero_q.pose.orientation.w = 0;
	assert_int_equal(b.edit(zero_q, "p", Role::phone, 1, "").code, ContentBook::invalid);
	assert_int_equal(b.edit(anchor("gone", 1, 4), "p", Role::phone, 1, "").code,
			 ContentBook::not_found);
	// an empty id gets the server's name
	const auto r = b.edit(anchor("", 1, 0), "p", Role::phone, 1, "srv-1");
	assert_int_equal(r.code, ContentBook::accepted);
	assert_string_equal(r.state.id, "srv-1");
	(void)b.edit(anchor("b", 1, 0), "p", Role::phone, 1, "");
	assert_int_equal(b.edit(anchor("c", 1, 0), "p", Role::phone, 1, "").code,
			 ContentBook::invalid); // full
}

void test_gateways_converge_whatever_order_updates_arrive_in(void **)
{
	// States of one anchor: v1, two concurrent v2s (a partition), v3 on top of one of them.
	std::vector<lodestone_v1_ContentAnchor> s = {anchor("a", 1, 1), anchor("a", 2, 2),
						     anchor("a", 3, 2), anchor("a", 4, 3)};
	s[0].updated_us = 10;
	s[1].updated_us = 20;
	s[2].updated_us = 20; // same time: the encoded bytes decide
	s[3].updated_us = 30;
	std::vector<int> order = {0, 1, 2, 3};
	bool first = true;
	lodestone_v1_ContentAnchor want{};
	do {
		ContentBook b;
		for (int i : order) {
			(void)b.merge(s[i]);
		}
		const auto *got = b.find("a");
		assert_non_null(got);
		if (first) {
			want = *got;
			first = false;
		}
		assert_int_equal(got->version, 3);
		assert_memory_equal(got, &want, sizeof(want));
	} while (std::next_permutation(order.begin(), order.end()));
	// the two v2s, in either order: the same winner, a remote conflict counted
	ContentBook x, y;
	(void)x.merge(s[1]);
	(void)x.merge(s[2]);
	(void)y.merge(s[2]);
	(void)y.merge(s[1]);
	assert_memory_equal(x.find("a"), y.find("a"), sizeof(lodestone_v1_ContentAnchor));
	assert_int_equal(x.counters().remote_conflicts + y.counters().remote_conflicts, 1);
}

} // namespace

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_create_then_edit_from_the_current_version),
		cmocka_unit_test(test_of_two_edits_from_one_version_the_second_is_a_conflict),
		cmocka_unit_test(test_phones_edit_only_their_own_anchors),
		cmocka_unit_test(test_bad_requests_are_refused),
		cmocka_unit_test(test_gateways_converge_whatever_order_updates_arrive_in),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
