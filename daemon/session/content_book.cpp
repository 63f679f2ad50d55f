// SPDX-License-Identifier: BSD-3-Clause
#include "session/content_book.hpp"

#include <cmath>
#include <cstring>

#include "ls_frame.h"
#include "session/wire.hpp"

namespace lodestone::session
{

const char *role_name(Role r)
{
	switch (r) {
	case Role::phone:
		return "phone";
	case Role::console:
		return "console";
	case Role::admin:
		return "admin";
	}
	return "phone";
}

bool parse_role(const std::string &s, Role &out)
{
	if (s == "phone") {
		out = Role::phone;
	} else if (s == "console") {
		out = Role::console;
	} else if (s == "admin") {
		out = Role::admin;
	} else {
		return false;
	}
	return true;
}

namespace
{

bool finite_pose(const lodestone_v1_Pose &p)
{
	const float v[] = {p.position.x,    p.position.y,    p.position.z,   p.orientation.w,
			   p.orientation.x, p.orientation.y, p.orientation.z};
	for (float x : v) {
		if (!std::isfinite(x) || std::fabs(x) > 1e6f) {
			return false;
		}
	}
	return true;
}

// Unit quaternion, or false when it is too far from one to be meant as a rotation.
bool normalize(lodestone_v1_Pose &p)
{
	if (!p.has_orientation) {
		p.has_orientation = true;
		p.orientation.w = 1;
		return true;
	}
	auto &q = p.orientation;
	const double n = std::sqrt(double(q.w) * q.w + double(q.x) * q.x + double(q.y) * q.y +
				   double(q.z) * q.z);
	if (!(n > 0.5 && n < 2.0)) {
		return false;
	}
	q.w = static_cast<float>(q.w / n);
	q.x = static_cast<float>(q.x / n);
	q.y = static_cast<float>(q.y / n);
	q.z = static_cast<float>(q.z / n);
	return true;
}

// Total order of anchor states for last-writer-wins.
int compare_states(const lodestone_v1_ContentAnchor &a, const lodestone_v1_ContentAnchor &b)
{
	if (a.version != b.version) {
		return a.version < b.version ? -1 : 1;
	}
	if (a.updated_us != b.updated_us) {
		return a.updated_us < b.updated_us ? -1 : 1;
	}
	ls_envelope ea{}, eb{};
	ea.which_body = eb.which_body = lodestone_v1_Envelope_content_tag;
	ea.body.content = a;
	eb.body.content = b;
	std::uint8_t ba[LS_FRAME_MAX_PAYLOAD], bb[LS_FRAME_MAX_PAYLOAD];
	std::size_t la = 0, lb = 0;
	if (ls_msg_encode(&ea, ba, sizeof(ba), &la) != 0 ||
	    ls_msg_encode(&eb, bb, sizeof(bb), &lb) != 0) {
		return 0;
	}
	const int c = std::memcmp(ba, bb, la < lb ? la : lb);
	if (c != 0) {
		return c < 0 ? -1 : 1;
	}
	return la == lb ? 0 : (la < lb ? -1 : 1);
}

} // namespace

ContentBook::Result ContentBook::edit(const lodestone_v1_ContentAnchor &req,
				      const std::string &device, Role role, std::uint64_t now_us,
				      const std::string &new_id)
{
	Result r{invalid, lodestone_v1_ContentAnchor{}, ""};
	std::string id = req.id;
	if (id.empty()) {
		if (req.version != 0) {
			c_.invalid++;
			r.why = "an edit names the anchor it changes";
			return r;
		}
		id = new_id;
	}
	auto it = book_.find(id);
	if (it == book_.end()) {
		if (req.version != 0) {
			c_.not_found++;
			r.code = not_found;
			r.why = "no such anchor";
			return r;
		}
		if (req.deleted) {
			c_.not_found++;
			r.code = not_found;
			r.why = "cannot delete an anchor that does not exist";
			return r;
		}
		lodestone_v1_ContentAnchor a = req;
		if (!a.has_pose || !finite_pose(a.pose) || !normalize(a.pose)) {
			c_.invalid++;
			r.why = "an anchor needs a finite pose and a rotation";
			return r;
		}
		if (book_.size() >= max_) {
			c_.invalid++;
			r.why = "the content book is full";
			return r;
		}
		copy_str(a.id, sizeof(a.id), id.c_str());
		copy_str(a.owner, sizeof(a.owner), device.c_str());
		a.version = 1;
		a.deleted = false;
		a.updated_us = now_us;
		book_[id] = a;
		c_.created++;
		r.code = accepted;
		r.state = a;
		return r;
	}
	lodestone_v1_ContentAnchor &cur = it->second;
	if (role == Role::phone && device != cur.owner) {
		c_.denied++;
		r.code = permission;
		r.state = cur;
		r.why = "only the owner (or a console/admin token) edits this anchor";
		return r;
	}
	if (req.version != cur.version) {
		c_.conflicts++;
		r.code = conflict;
		r.state = cur;
		r.why = req.version == 0 ? "an anchor with this id exists"
					 : "edited from a stale version; rebase on the current one";
		return r;
	}
	lodestone_v1_ContentAnchor a = cur;
	if (req.deleted) {
		a.deleted = true;
	} else {
		if (req.has_pose) {
			lodestone_v1_Pose p = req.pose;
			if (!finite_pose(p) || !normalize(p)) {
				c_.invalid++;
				r.why = "an anchor needs a finite pose and a rotation";
				return r;
			}
			a.pose = p;
			a.has_pose = true;
		}
		a.payload = req.payload;
		a.deleted = false;
	}
	a.version = cur.version + 1;
	a.updated_us = now_us > cur.updated_us ? now_us : cur.updated_us + 1;
	cur = a;
	(a.deleted ? c_.deleted : c_.updated)++;
	r.code = accepted;
	r.state = a;
	return r;
}

bool ContentBook::merge(const lodestone_v1_ContentAnchor &remote)
{
	if (remote.id[0] == '\0' || remote.version == 0) {
		c_.invalid++;
		return false;
	}
	auto it = book_.find(remote.id);
	if (it == book_.end()) {
		if (book_.size() >= max_) {
			c_.invalid++;
			return false;
		}
		book_[remote.id] = remote;
		c_.remote_applied++;
		return true;
	}
	const int c = compare_states(remote, it->second);
	if (c <= 0) {
		c_.remote_stale += c < 0 ? 1 : 0; // equal: our own update echoed back
		return false;
	}
	if (remote.version == it->second.version) {
		c_.remote_conflicts++; // two gateways accepted different edits of one version
	}
	it->second = remote;
	c_.remote_applied++;
	return true;
}

void ContentBook::load(const lodestone_v1_ContentAnchor &a)
{
	book_[a.id] = a;
}

const lodestone_v1_ContentAnchor *ContentBook::find(const std::string &id) const
{
	auto it = book_.find(id);
	return it == book_.end() ? nullptr : &it->second;
}

void ContentBook::for_each(const std::function<void(const lodestone_v1_ContentAnchor &)> &f) const
{
	for (const auto &[id, a] : book_) {
		f(a);
	}
}

} // namespace lodestone::session
