// SPDX-License-Identifier: BSD-3-Clause
//
// ContentBook: the shared AR content — ContentAnchors in F_BEAC — and the rules for editing it.
//
// Version rule (optimistic concurrency, compare-and-set on a per-anchor version):
//   - an anchor is created by sending it with version 0 and an id nobody uses yet; the server
//     gives it version 1 and makes the sender its owner;
//   - every later change (move, new payload, delete = tombstone, revive) carries the version it
//     was made from; it is accepted only if that is the current version, and the result gets
//     current + 1. An edit from an older version is a conflict: rejected (ERROR_CONFLICT),
//     counted, and the editor is sent the current anchor to rebase on. So of concurrent edits
//     from the same version the first to reach the server wins, and no edit is silently lost;
//   - a phone edits only anchors it owns; console and admin tokens edit any.
// Between gateways (MQTT, see daemon/README.md) anchor states merge by last-writer-wins on
// (version, updated_us, encoded bytes): every gateway ends with the same state whatever order
// updates arrive in. Two gateways that accepted different edits of the same version (a
// partition) count a remote conflict; the larger tuple wins everywhere.
//
// Pure: times are arguments; ids for server-named anchors are the caller's.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <string>

#include "ls_msg.h"

namespace lodestone::session
{

enum class Role : std::uint8_t {
	phone = 0,
	console = 1,
	admin = 2
};
const char *role_name(Role r);
bool parse_role(const std::string &s, Role &out);

struct ContentCounters {
	std::uint64_t created = 0, updated = 0, deleted = 0;
	std::uint64_t conflicts = 0, denied = 0, not_found = 0, invalid = 0;
	std::uint64_t remote_applied = 0, remote_conflicts = 0, remote_stale = 0;
};

class ContentBook
{
      public:
	enum Code {
		accepted,
		conflict,   ///< stale version (or creating an id in use)
		permission, ///< not the owner and not console/admin
		not_found,  ///< an edit of an id that does not exist
		invalid,    ///< missing pose, non-finite numbers, book full
	};
	struct Result {
		Code code;
		lodestone_v1_ContentAnchor state; ///< the anchor now (accepted, conflict)
		const char *why;
	};

	explicit ContentBook(std::size_t max_anchors = 10000) : max_(max_anchors)
	{
	}

	/**
	 * Apply an edit request from a device.
	 * @param req     the anchor as the device wants it; req.version = the version edited from
	 * @param new_id  id to give an anchor created with an empty id
	 */
	Result edit(const lodestone_v1_ContentAnchor &req, const std::string &device, Role role,
		    std::uint64_t now_us, const std::string &new_id);

	/// Merge an anchor state from another gateway. @return true if the local state changed.
	bool merge(const lodestone_v1_ContentAnchor &remote);

	/// Put a stored anchor back (startup).
	void load(const lodestone_v1_ContentAnchor &a);

	const lodestone_v1_ContentAnchor *find(const std::string &id) const;
	std::size_t size() const noexcept
	{
		return book_.size();
	}
	void for_each(const std::function<void(const lodestone_v1_ContentAnchor &)> &f) const;
	const ContentCounters &counters() const noexcept
	{
		return c_;
	}

      private:
	std::size_t max_;
	std::map<std::string, lodestone_v1_ContentAnchor> book_;
	ContentCounters c_;
};

} // namespace lodestone::session
