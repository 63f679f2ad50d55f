// SPDX-License-Identifier: BSD-3-Clause
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "console/console.hpp"
#include "service/json_escape.hpp"
#include "session/map_sync.hpp"

namespace lodestone::console
{

namespace
{

// A recursive-descent check of RFC 8259's grammar (§2-§7); no values are built.
class JsonCheck
{
      public:
	JsonCheck(std::string_view s, int max_depth) : s_(s), max_depth_(max_depth)
	{
	}
	bool all()
	{
		ws();
		if (!value(0)) {
			return false;
		}
		ws();
		return i_ == s_.size();
	}

      private:
	bool value(int depth)
	{
		if (i_ >= s_.size()) {
			return false;
		}
		switch (s_[i_]) {
		case '{':
			return object(depth + 1);
		case '[':
			return array(depth + 1);
		case '"':
			return string();
		case 't':
			return word("true");
		case 'f':
			return word("false");
		case 'n':
			return word("null");
		default:
			return number();
		}
	}
	bool object(int depth)
	{
		if (depth > max_depth_) {
			return false;
		}
		i_++;
		ws();
		if (peek('}')) {
			i_++;
			return true;
		}
		for (;;) {
			ws();
			if (!peek('"') || !string()) {
				return false;
			}
			ws();
			if (!peek(':')) {
				return false;
			}
			i_++;
			ws();
			if (!value(depth)) {
				return false;
			}
			ws();
			if (peek('}')) {
				i_++;
				return true;
			}
			if (!peek(',')) {
				return false;
			}
			i_++;
		}
	}
	bool array(int depth)
	{
		if (depth > max_depth_) {
			return false;
		}
		i_++;
		ws();
		if (peek(']')) {
			i_++;
			return true;
		}
		for (;;) {
			ws();
			if (!value(depth)) {
				return false;
			}
			ws();
			if (peek(']')) {
				i_++;
				return true;
			}
			if (!peek(',')) {
				return false;
			}
			i_++;
		}
	}
	bool string()
	{
		i_++; // the opening quote
		while (i_ < s_.size()) {
			const auto c = static_cast<unsigned char>(s_[i_++]);
			if (c == '"') {
				return true;
			}
			if (c < 0x20) {
				return false;
			}
			if (c == '\\') {
				if (i_ >= s_.size()) {
					return false;
				}
				const char e = s_[i_++];
				if (e == 'u') {
					for (int k = 0; k < 4; k++, i_++) {
						if (i_ >= s_.size() ||
						    !std::isxdigit(
							    static_cast<unsigned char>(s_[i_]))) {
							return false;
						}
					}
				} else if (!std::strchr("\"\\/bfnrt", e) || e == 0) {
					return false;
				}
			} else if (c >= 0x80 && !utf8(c)) {
				return false;
			}
		}
		return false;
	}
	// the continuation bytes of a UTF-8 sequence whose lead byte @p c was just read
	bool utf8(unsigned char c)
	{
		int more = c >= 0xf0 && c <= 0xf4  ? 3
			   : c >= 0xe0             ? 2
			   : c >= 0xc2 && c < 0xe0 ? 1
						   : -1;
		if (more < 0 || c > 0xf4) {
			return false;
		}
		for (; more > 0; more--, i_++) {
			if (i_ >= s_.size() ||
			    (static_cast<unsigned char>(s_[i_]) & 0xc0) != 0x80) {
				return false;
			}
		}
		return true;
	}
	bool number()
	{
		const std::size_t start = i_;
		if (peek('-')) {
			i_++;
		}
		if (peek('0')) {
			i_++;
		} else if (!digits()) {
			return false;
		}
		if (peek('.')) {
			i_++;
			if (!digits()) {
				return false;
			}
		}
		if (peek('e') || peek('E')) {
			i_++;
			if (peek('+') || peek('-')) {
				i_++;
			}
			if (!digits()) {
				return false;
			}
		}
		return i_ > start;
	}
	bool digits()
	{
		const std::size_t start = i_;
		while (i_ < s_.size() && s_[i_] >= '0' && s_[i_] <= '9') {
			i_++;
		}
		return i_ > start;
	}
	bool word(const char *w)
	{
		const std::size_t n = std::strlen(w);
		if (s_.compare(i_, n, w) != 0) {
			return false;
		}
		i_ += n;
		return true;
	}
	bool peek(char c) const
	{
		return i_ < s_.size() && s_[i_] == c;
	}
	void ws()
	{
		while (i_ < s_.size() &&
		       (s_[i_] == ' ' || s_[i_] == '\t' || s_[i_] == '\n' || s_[i_] == '\r')) {
			i_++;
		}
	}

	std::string_view s_;
	int max_depth_;
	std::size_t i_ = 0;
};

// The number after "key": in a flat JSON object (lodestoned's own map/version payload); NaN
// when absent.
double json_number(const std::string &s, const char *key)
{
	const std::string k = std::string("\"") + key + "\":";
	const auto at = s.find(k);
	if (at == std::string::npos) {
		return NAN;
	}
	char *end = nullptr;
	const double v = std::strtod(s.c_str() + at + k.size(), &end);
	return end == s.c_str() + at + k.size() ? NAN : v;
}

} // namespace

bool json_valid(std::string_view s, int max_depth)
{
	return JsonCheck(s, max_depth).all();
}

std::string json_string(std::string_view s)
{
	return "\"" + service::json_escape(s) + "\"";
}

Model::Model(std::string prefix, double cell_m, ModelLimits lim)
    : prefix_(std::move(prefix)), cell_m_(cell_m), lim_(lim)
{
}

Model::Kind Model::bad(const std::string &topic, const char *why)
{
	malformed_++;
	last_malformed_ = topic + ": " + why;
	return Kind::malformed;
}

Model::Kind Model::apply(const std::string &topic, const std::vector<std::uint8_t> &payload,
			 double now_s)
{
	messages_++;
	const std::string head = prefix_ + "/";
	if (topic.compare(0, head.size(), head) != 0) {
		return Kind::ignored;
	}
	const std::string rest = topic.substr(head.size());
	if (rest.compare(0, 9, "sync/map/") == 0) {
		// sync/map/GATEWAY/SEGMENT: a MapContribution; empty: the retained state cleared
		const std::string key = rest.substr(9);
		if (payload.empty()) {
			return segments_.erase(key) ? Kind::map : Kind::ignored;
		}
		session::SegmentState st;
		if (!session::decode_contribution(payload.data(), payload.size(), st)) {
			return bad(topic, "not a MapContribution");
		}
		auto it = segments_.find(key);
		if (it != segments_.end() && st.revision < it->second.revision) {
			return Kind::ignored; // an older state than the one we hold
		}
		if (st.state == 2 || st.cells.empty()) {
			return segments_.erase(key) ? Kind::map : Kind::ignored;
		}
		if (it == segments_.end()) {
			if (segments_.size() >= lim_.max_segments) {
				dropped_++;
				return Kind::dropped;
			}
			it = segments_.emplace(key, Segment{}).first;
		}
		it->second.revision = st.revision;
		it->second.cells = std::move(st.cells);
		return Kind::map;
	}
	if (rest.compare(0, 5, "sync/") == 0) {
		return Kind::
			ignored; // content and calibrations between gateways: binary, not shown
	}
	auto it = topics_.find(topic);
	if (payload.empty()) {
		// a retained message cleared (a beacon taken out of the store, say)
		if (it == topics_.end()) {
			return Kind::ignored;
		}
		topics_.erase(it);
		return Kind::json;
	}
	if (payload.size() > lim_.max_payload) {
		return bad(topic, "payload too large");
	}
	const std::string_view text(reinterpret_cast<const char *>(payload.data()), payload.size());
	if (!json_valid(text)) {
		return bad(topic, "not JSON");
	}
	if (it == topics_.end()) {
		if (topics_.size() >= lim_.max_topics) {
			dropped_++;
			return Kind::dropped;
		}
		it = topics_.emplace(topic, Topic{}).first;
	}
	it->second.payload.assign(text);
	it->second.t = now_s;
	if (rest.compare(0, 7, "device/") == 0 && rest.size() > 12 &&
	    rest.compare(rest.size() - 5, 5, "/pose") == 0) {
		add_trail(it->second, now_s);
	}
	if (rest == "map/version") {
		const double c = json_number(it->second.payload, "cell_m");
		const double v = json_number(it->second.payload, "version");
		const double h = json_number(it->second.payload, "half_life_days");
		if (std::isfinite(c) && c > 0) {
			cell_m_ = c;
		}
		if (!half_life_fixed_ && std::isfinite(h) && h > 0) {
			half_life_days_ = h;
		}
		if (std::isfinite(v) && v >= 0) {
			map_version_ = static_cast<std::uint64_t>(v);
		}
	}
	return Kind::json;
}

// A pose's position, if it has one and is past initialization (as the page draws it): its
// status (a name, or the enum's number; absent is 0, POSE_INITIALIZING, as proto3 JSON leaves a
// default out), its position object's x and y (absent: 0), its time_us.
void Model::add_trail(Topic &t, double now_s) const
{
	const std::string &p = t.payload;
	const auto st = p.find("\"status\":");
	if (st == std::string::npos) {
		return;
	}
	const std::size_t v = st + 9;
	if (v < p.size() && p[v] == '"') {
		if (p.compare(v, 19, "\"POSE_INITIALIZING\"") == 0) {
			return;
		}
	} else if (!(json_number(p, "status") > 0)) {
		return;
	}
	const auto pos = p.find("\"position\":{");
	if (pos == std::string::npos) {
		return;
	}
	const auto end = p.find('}', pos);
	if (end == std::string::npos) {
		return;
	}
	const std::string vec = p.substr(pos + 11, end - pos - 11);
	const double x = json_number(vec, "x"), y = json_number(vec, "y");
	TrailPoint q;
	q.x = std::isnan(x) ? 0 : x;
	q.y = std::isnan(y) ? 0 : y;
	if (!std::isfinite(q.x) || !std::isfinite(q.y)) {
		return;
	}
	q.t = now_s;
	const auto tu = p.find("\"time_us\":\"");
	if (tu != std::string::npos) {
		const auto e = p.find('"', tu + 11);
		if (e != std::string::npos) {
			q.time_us = p.substr(tu + 11, e - tu - 11);
		}
	}
	if (!t.trail.empty() && !q.time_us.empty() && t.trail.back().time_us == q.time_us) {
		return; // the same pose again (a reconnect's repeat)
	}
	t.trail.push_back(std::move(q));
	if (t.trail.size() > lim_.max_trail) {
		t.trail.erase(t.trail.begin(),
			      t.trail.begin() +
				      static_cast<std::ptrdiff_t>(t.trail.size() - lim_.max_trail));
	}
}

std::string Model::topics_json(double now_s, std::uint64_t now_us) const
{
	std::string o = "\"topics\":{";
	bool first = true;
	char b[160];
	for (const auto &[name, t] : topics_) {
		if (!first) {
			o += ',';
		}
		first = false;
		o += json_string(name) + ":{\"payload\":" + t.payload;
		if (!t.trail.empty()) {
			o += ",\"trail\":[";
			for (std::size_t i = 0; i < t.trail.size(); i++) {
				const TrailPoint &q = t.trail[i];
				std::snprintf(b, sizeof(b), "%s[%.3f,%.3f,%.3f,", i ? "," : "", q.x,
					      q.y, now_s > q.t ? now_s - q.t : 0.0);
				o += b + json_string(q.time_us) + "]";
			}
			o += "]";
		}
		std::snprintf(b, sizeof(b), ",\"age_s\":%.3f}", now_s > t.t ? now_s - t.t : 0.0);
		o += b;
	}
	return o + "},\"map\":" + map_json(now_us);
}

std::string Model::map_json(std::uint64_t now_us) const
{
	std::unordered_map<session::CellKey, session::CellSums> sum;
	for (const auto &[key, seg] : segments_) {
		// as a gateway decays another's segment when it takes it in
		const double f =
			now_us > 0 && half_life_days_ > 0
				? session::segment_decay(seg.revision, now_us, half_life_days_)
				: 1.0;
		for (const auto &[k, c] : seg.cells) {
			sum[k].add(c, f);
		}
	}
	std::vector<std::pair<session::CellKey, session::CellSums>> cells(sum.begin(), sum.end());
	std::sort(cells.begin(), cells.end(),
		  [](const auto &a, const auto &b) { return a.first < b.first; });
	char b[160];
	std::snprintf(b, sizeof(b),
		      "{\"cell_m\":%.6g,\"segments\":%zu,\"version\":%llu,\"cells\":[", cell_m_,
		      segments_.size(), static_cast<unsigned long long>(map_version_));
	std::string o = b;
	bool first = true;
	for (const auto &[k, c] : cells) {
		if (!(c.n > 0) || !std::isfinite(c.c) || !std::isfinite(c.s)) {
			continue;
		}
		const auto ix = static_cast<std::int32_t>(static_cast<std::uint64_t>(k) >> 32);
		const auto iy = static_cast<std::int32_t>(static_cast<std::uint32_t>(k));
		const double r = std::hypot(c.c, c.s) / c.n;
		std::snprintf(b, sizeof(b), "%s[%d,%d,%.4f,%.4g,%.3f]", first ? "" : ",", ix, iy,
			      std::atan2(c.s, c.c), c.n, r > 1 ? 1.0 : r);
		o += b;
		first = false;
	}
	return o + "]}";
}

std::string Model::msg_json(const std::string &topic) const
{
	const auto it = topics_.find(topic);
	return "{\"topic\":" + json_string(topic) +
	       ",\"payload\":" + (it == topics_.end() ? std::string("null") : it->second.payload) +
	       "}";
}

std::string snapshot_page(const std::string &state_json)
{
	// "</" inside the element would end it early; "<\/" is the same JSON
	std::string j;
	j.reserve(state_json.size());
	for (std::size_t i = 0; i < state_json.size(); i++) {
		j += state_json[i];
		if (state_json[i] == '<' && i + 1 < state_json.size() && state_json[i + 1] == '/') {
			j += '\\';
		}
	}
	std::string page = kConsolePage;
	const std::string el =
		"<script id=\"lodestone-snapshot\" type=\"application/json\">" + j + "</script>\n";
	const auto at = page.find("<script>");
	page.insert(at == std::string::npos ? page.size() : at, el);
	return page;
}

} // namespace lodestone::console
