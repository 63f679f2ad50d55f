// SPDX-License-Identifier: BSD-3-Clause
//
// LinkIn: the receive side of a framed stream. Its invariants (session/link.hpp): every byte
// accounted, every envelope delivered at most once and in increasing seq, every rejection
// counted in its own LinkStats class.
#include <cstring>
#include <vector>

#include "ls_frame.h"
#include "ls_msg.h"
#include "session/link.hpp"
extern "C" {
#include "vectors.h"
}
#include "cmocka_cpp.hpp"

using lodestone::session::LinkIn;

namespace
{

std::vector<std::uint8_t> frame(std::uint32_t seq, pb_size_t body = lodestone_v1_Envelope_mag_tag)
{
	ls_envelope e{};
	e.seq = seq;
	e.which_body = body;
	if (body == lodestone_v1_Envelope_mag_tag) {
		e.body.mag.time_us = 1000u + seq;
	}
	std::uint8_t b[LS_FRAME_MAX_LEN];
	std::size_t n = 0;
	assert_int_equal(ls_msg_frame(&e, b, sizeof(b), &n), 0);
	return {b, b + n};
}

struct Seen {
	std::vector<std::uint32_t> seqs;
	int verdicts[6] = {};
};

Seen feed(LinkIn &l, const std::vector<std::uint8_t> &bytes, std::size_t chunk = 0)
{
	Seen s;
	std::size_t off = 0;
	while (off < bytes.size()) {
		const std::size_t n =
			chunk ? std::min(chunk, bytes.size() - off) : bytes.size() - off;
		const std::size_t used =
			l.feed(bytes.data() + off, n, [&](LinkIn::Verdict v, const ls_envelope &e) {
				s.verdicts[v]++;
				if (v == LinkIn::deliver) {
					s.seqs.push_back(e.seq);
				}
				return true;
			});
		assert_int_equal(used, n); // a handler that goes on takes everything
		off += n;
	}
	return s;
}

void append(std::vector<std::uint8_t> &a, const std::vector<std::uint8_t> &b)
{
	a.insert(a.end(), b.begin(), b.end());
}

void test_sequence_rules_count_each_class_and_deliver_once(void **)
{
	LinkIn l;
	std::vector<std::uint8_t> s;
	for (std::uint32_t q : {1u, 2u, 2u, 6u, 4u, 7u, 3u}) {
		append(s, frame(q));
	}
	append(s, frame(0));                                  // unnumbered mag: refused
	append(s, frame(0, lodestone_v1_Envelope_hello_tag)); // hello may be unnumbered
	const Seen r = feed(l, s, 5);
	assert_int_equal(r.seqs.size(), 5);
	const std::uint32_t want[] = {1, 2, 6, 7, 0};
	for (int i = 0; i < 5; i++) {
		assert_int_equal(r.seqs[i], want[i]);
	}
	const auto st = l.stats();
	assert_int_equal(st.frames_ok, 9);
	assert_int_equal(st.messages_duplicate, 1);    // the second 2
	assert_int_equal(st.messages_out_of_order, 2); // 4 and 3 (never seen, older than 6)
	assert_int_equal(st.messages_lost, 3);         // 3, 4, 5 were skipped when 6 came
	assert_int_equal(st.messages_unsupported, 1);
}

void test_a_first_seq_above_one_counts_the_missing_ones(void **)
{
	LinkIn l;
	(void)feed(l, frame(5));
	assert_int_equal(l.stats().messages_lost, 4);
}

void test_damaged_frames_are_counted_and_the_stream_goes_on(void **)
{
	// every golden vector with each bit flipped, each followed by an intact numbered frame
	LinkIn l;
	std::vector<std::uint8_t> s;
	std::uint32_t seq = 0, damaged = 0;
	for (std::size_t v = 0; v < ls_vectors_count; v++) {
		std::uint8_t buf[LS_FRAME_MAX_LEN];
		std::size_t n = 0;
		ls_envelope env;
		assert_int_equal(ls_vector_frame(&ls_vectors[v], &env, buf, sizeof(buf), &n), 0);
		for (std::size_t bit = 0; bit < n * 8; bit++) {
			std::vector<std::uint8_t> bad(buf, buf + n);
			bad[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
			append(s, bad);
			append(s, frame(++seq));
			damaged++;
		}
		for (std::size_t k = 1; k < n; k++) {
			append(s, std::vector<std::uint8_t>(buf, buf + k));
			append(s, frame(++seq));
			damaged++;
		}
	}
	const Seen r = feed(l, s, 97);
	assert_int_equal(r.seqs.size(), seq);
	for (std::uint32_t i = 0; i < seq; i++) {
		assert_int_equal(r.seqs[i], i + 1);
	}
	const auto st = l.stats();
	assert_int_equal(st.messages_lost, 0);
	assert_int_equal(st.messages_duplicate, 0);
	assert_true(st.frames_bad_crc > damaged / 2);
	assert_true(st.bytes_skipped > 0);
	// a version-2 header is reported, not delivered
	assert_true(r.verdicts[LinkIn::bad_version] > 0);
}

void test_a_handler_that_stops_keeps_the_rest_for_the_next_feed(void **)
{
	LinkIn l;
	std::vector<std::uint8_t> s;
	append(s, frame(1));
	append(s, frame(2));
	append(s, frame(3));
	int calls = 0;
	const std::size_t used =
		l.feed(s.data(), s.size(),
		       [&](LinkIn::Verdict, const ls_envelope &) { return ++calls < 2; });
	assert_int_equal(calls, 2);
	// what was not taken, and what the decoder holds, come out with the next feed (a
	// feed of no new bytes drains the decoder)
	int more = 0;
	(void)l.feed(s.data() + used, s.size() - used,
		     [&](LinkIn::Verdict v, const ls_envelope &e) {
			     more += v == LinkIn::deliver && e.seq == 3;
			     return true;
		     });
	assert_int_equal(more, 1);
}

} // namespace

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_sequence_rules_count_each_class_and_deliver_once),
		cmocka_unit_test(test_a_first_seq_above_one_counts_the_missing_ones),
		cmocka_unit_test(test_damaged_frames_are_counted_and_the_stream_goes_on),
		cmocka_unit_test(test_a_handler_that_stops_keeps_the_rest_for_the_next_feed),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
