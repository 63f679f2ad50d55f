// SPDX-License-Identifier: BSD-3-Clause
//
// The phone's GATT client (daemon/transport/ble.hpp) against the tag's GATT server core
// (firmware/ble/gatt_server.h) over a SOCK_SEQPACKET socketpair, which keeps ATT's one PDU per
// message like the kernel's L2CAP channel. Discovery, notifications in order, every kind of
// bad notification counted and skipped (PROTOCOL.md "BLE GATT relay"), config read and write,
// link loss.
#include <atomic>
#include <cerrno>
#include <cstring>
#include <mutex>
#include <poll.h>
#include <sys/socket.h>
#include <thread>
#include <unistd.h>
#include <vector>

#include "gatt_server.h"
#include "transport/ble.hpp"

#include "../../cmocka.hpp" // last: its fail() macro breaks <ios>

using lodestone::transport::BleTag;
using lodestone::transport::BleTagOptions;

namespace
{

// A tag: the server core answering on one end of the socketpair, in its own thread.
struct Tag {
	gatt_server s{};
	std::mutex mu;
	int fd = -1;
	std::atomic<bool> stop{false};
	std::thread t;
	int refuse = 0; // on_config verdict

	static int on_config(void *ctx, const lodestone_v1_BeaconConfig *)
	{
		return static_cast<Tag *>(ctx)->refuse;
	}
	explicit Tag(int f) : fd(f)
	{
		gatt_server_init(&s, "lodestone-tag-256");
		s.on_config = on_config;
		s.on_config_ctx = this;
		lodestone_v1_BeaconConfig c = lodestone_v1_BeaconConfig_init_zero;

		c.id = 256;
		c.config_version = 4;
		assert_int_equal(gatt_server_set_config(&s, &c), 0);
		t = std::thread([this]() {
			while (!stop) {
				pollfd p{fd, POLLIN, 0};

				if (poll(&p, 1, 10) <= 0) {
					continue;
				}
				std::uint8_t in[512], out[LS_ATT_MTU_MAX];
				ssize_t n = recv(fd, in, sizeof(in), 0);

				if (n <= 0) {
					return;
				}
				std::lock_guard<std::mutex> g(mu);
				std::size_t m = gatt_server_handle(
					&s, in, static_cast<std::size_t>(n), out, sizeof(out));

				if (m > 0) {
					(void)send(fd, out, m, MSG_NOSIGNAL);
				}
			}
		});
	}
	~Tag()
	{
		stop = true;
		t.join();
		if (fd >= 0) {
			close(fd);
		}
	}
	// Notify a range with Envelope.seq forced to @p seq (0: the server's own numbering).
	void range(std::int32_t mm, std::uint32_t seq = 0)
	{
		ls_envelope e{};
		std::uint8_t pdu[LS_ATT_MTU_MAX];
		std::size_t n = 0;

		e.which_body = lodestone_v1_Envelope_range_tag;
		e.body.range.tag_id = 256;
		e.body.range.range_mm = mm;
		std::lock_guard<std::mutex> g(mu);
		assert_int_equal(gatt_server_notify(&s, &e, pdu, sizeof(pdu), &n), 0);
		if (seq != 0) {
			e.seq = seq;
			std::size_t len = 0;

			assert_int_equal(ls_msg_encode(&e, pdu + 3, sizeof(pdu) - 3, &len), 0);
			n = len + 3;
		}
		raw(pdu, n);
	}
	void raw(const std::uint8_t *p, std::size_t n)
	{
		assert_int_equal(send(fd, p, n, MSG_NOSIGNAL), static_cast<ssize_t>(n));
	}
};

struct Pair {
	int a = -1, b = -1;
	Pair()
	{
		int sv[2];

		assert_int_equal(socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, sv), 0);
		a = sv[0];
		b = sv[1];
	}
};

// Read until @p want envelopes came or a second passed; their range_mm in order.
std::vector<std::int32_t> drain(BleTag &c, std::size_t want)
{
	std::vector<std::int32_t> got;

	for (int i = 0; i < 100 && got.size() < want; i++) {
		ls_envelope e;

		if (c.read(e, 10, 0) && e.which_body == lodestone_v1_Envelope_range_tag) {
			got.push_back(e.body.range.range_mm);
		}
	}
	return got;
}

void test_discovery_enables_notifications_and_ranges_arrive_in_order(void **)
{
	Pair p;
	Tag tag(p.b);
	BleTag c(BleTagOptions{});

	assert_int_equal(c.attach(p.a, 1000), 0);
	assert_int_equal(c.mtu(), LS_ATT_MTU_MAX);
	assert_true(tag.s.notify_on);
	for (int k = 1; k <= 20; k++) {
		tag.range(1000 * k);
	}
	auto got = drain(c, 20);

	assert_int_equal(got.size(), 20);
	for (int k = 1; k <= 20; k++) {
		assert_int_equal(got[k - 1], 1000 * k);
	}
	assert_int_equal(c.stats().lost, 0);
	assert_int_equal(c.stats().connects, 1);
}

void test_bad_notifications_are_counted_and_skipped(void **)
{
	Pair p;
	Tag tag(p.b);
	BleTag c(BleTagOptions{});

	assert_int_equal(c.attach(p.a, 1000), 0);
	tag.range(1, 10);
	// short: opcode and half a handle
	const std::uint8_t short_pdu[2] = {LS_ATT_NOTIFY, GATT_H_RANGE};

	tag.raw(short_pdu, sizeof(short_pdu));
	// another handle
	std::uint8_t other[5] = {LS_ATT_NOTIFY, GATT_H_STATS, 0, 0x08, 0x01};

	tag.raw(other, sizeof(other));
	// longer than MTU - 3 of value
	std::vector<std::uint8_t> big(LS_ATT_MTU_MAX + 10, 0);

	big[0] = LS_ATT_NOTIFY;
	big[1] = GATT_H_RANGE;
	tag.raw(big.data(), big.size());
	// not an Envelope
	std::uint8_t junk[6] = {LS_ATT_NOTIFY, GATT_H_RANGE, 0, 0xFF, 0xFF, 0xFF};

	tag.raw(junk, sizeof(junk));
	tag.range(2, 10); // duplicate
	tag.range(3, 7);  // out of order
	tag.range(4, 13); // 11 and 12 lost
	auto got = drain(c, 2);

	assert_int_equal(got.size(), 2);
	assert_int_equal(got[0], 1);
	assert_int_equal(got[1], 4);
	const auto &s = c.stats();

	assert_int_equal(s.short_pdus, 1);
	assert_int_equal(s.other_handle, 1);
	assert_int_equal(s.oversize, 1);
	assert_int_equal(s.malformed, 1);
	assert_int_equal(s.duplicate, 1);
	assert_int_equal(s.out_of_order, 1);
	assert_int_equal(s.lost, 2);
	assert_int_equal(s.envelopes, 2);
}

void test_config_round_trip_and_refusal(void **)
{
	Pair p;
	Tag tag(p.b);
	BleTag c(BleTagOptions{});
	lodestone_v1_BeaconConfig now{}, next{};

	assert_int_equal(c.attach(p.a, 1000), 0);
	assert_int_equal(c.read_config(now, 1000), 0);
	assert_int_equal(now.config_version, 4);
	next.config_version = 5;
	next.tdma_slot = 1;
	next.tdma_slot_count = 3;
	assert_int_equal(c.write_config(next, 1000), 0);
	assert_int_equal(c.read_config(now, 1000), 0);
	assert_int_equal(now.config_version, 5);
	assert_int_equal(now.tdma_slot_count, 3);
	tag.refuse = -EINVAL;
	next.config_version = 6;
	assert_int_equal(c.write_config(next, 1000), -EPERM);
	assert_int_equal(c.read_config(now, 1000), 0);
	assert_int_equal(now.config_version, 5);
	// Ranges notified while the requests were in flight are not lost.
	lodestone_v1_LinkStats st{};

	tag.range(77);
	assert_int_equal(c.read_stats(st, 1000), 0);
	auto got = drain(c, 1);

	assert_int_equal(got.size(), 1);
	assert_int_equal(got[0], 77);
}

void test_link_loss_is_counted_and_never_fatal(void **)
{
	Pair p;
	BleTag c(BleTagOptions{}); // no address: it cannot reconnect by itself, only report
	{
		Tag tag(p.b);

		assert_int_equal(c.attach(p.a, 1000), 0);
		tag.range(5);
		assert_int_equal(drain(c, 1).size(), 1);
	} // the tag goes away: its end closes
	ls_envelope e;

	for (int i = 0; i < 10; i++) {
		assert_false(c.read(e, 10, 0));
	}
	assert_false(c.connected());
	assert_int_equal(c.stats().disconnects, 1);
	// A new connection (the tag back in range) is a new stream: seq 1 is accepted again.
	Pair q;
	Tag again(q.b);

	assert_int_equal(c.attach(q.a, 1000), 0);
	again.range(6);
	auto got = drain(c, 1);

	assert_int_equal(got.size(), 1);
	assert_int_equal(got[0], 6);
	assert_int_equal(c.stats().connects, 2);
}

void test_a_server_without_the_service_is_refused(void **)
{
	Pair p;
	// A peer that answers every request with an error (no Lodestone service there).
	std::thread t([fd = p.b]() {
		std::uint8_t in[512];

		for (;;) {
			ssize_t n = recv(fd, in, sizeof(in), 0);

			if (n <= 0) {
				return;
			}
			std::uint8_t e[5] = {LS_ATT_ERROR_RSP, in[0], 1, 0, LS_ATT_E_NOT_FOUND};

			if (in[0] == LS_ATT_MTU_REQ) {
				std::uint8_t m[3] = {LS_ATT_MTU_RSP, 23, 0};

				(void)send(fd, m, 3, MSG_NOSIGNAL);
				continue;
			}
			(void)send(fd, e, 5, MSG_NOSIGNAL);
		}
	});
	BleTag c(BleTagOptions{});

	assert_int_equal(c.attach(p.a, 1000), -ENOENT);
	assert_false(c.connected());
	// one failed connect, counted once, with its reason
	assert_int_equal(c.stats().connect_failures, 1);
	assert_int_equal(c.stats().last_connect_error, -ENOENT);
	assert_int_equal(c.stats().connects, 0);
	shutdown(p.b, SHUT_RDWR);
	t.join();
	close(p.b);
}

} // namespace

int main()
{
	const CMUnitTest tests[] = {
		cmocka_unit_test(test_discovery_enables_notifications_and_ranges_arrive_in_order),
		cmocka_unit_test(test_bad_notifications_are_counted_and_skipped),
		cmocka_unit_test(test_config_round_trip_and_refusal),
		cmocka_unit_test(test_link_loss_is_counted_and_never_fatal),
		cmocka_unit_test(test_a_server_without_the_service_is_refused),
	};

	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
