// SPDX-License-Identifier: BSD-3-Clause
#include "store/store.hpp"

#include "session/wire.hpp"

#include <cerrno>
#include <cstring>
#include <ctime>
#include <sqlite3.h>
#include <sys/random.h>

#include <openssl/evp.h>

namespace lodestone::store
{

namespace
{

// Schema version 1. New versions add a migration step in migrate(); never edit these.
constexpr const char *kSchema = R"SQL(
CREATE TABLE IF NOT EXISTS meta(
  key TEXT PRIMARY KEY,
  value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS devices(
  id TEXT PRIMARY KEY,
  token_sha256 TEXT NOT NULL UNIQUE,
  role TEXT NOT NULL CHECK (role IN ('phone', 'console', 'admin')),
  created_us INTEGER NOT NULL,
  revoked_us INTEGER NOT NULL DEFAULT 0,
  weight REAL NOT NULL DEFAULT -1);
CREATE TABLE IF NOT EXISTS beacons(
  id INTEGER PRIMARY KEY,
  x REAL NOT NULL, y REAL NOT NULL, z REAL NOT NULL,
  tx_antenna_delay INTEGER NOT NULL DEFAULT 0,
  rx_antenna_delay INTEGER NOT NULL DEFAULT 0,
  tdma_slot INTEGER NOT NULL DEFAULT 0,
  name TEXT NOT NULL DEFAULT '',
  updated_us INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS beacon_health(
  id INTEGER PRIMARY KEY,
  uptime_ms INTEGER, attempts INTEGER, successes INTEGER, timeouts INTEGER,
  rx_errors INTEGER, resets INTEGER, temperature_c REAL, voltage_v REAL,
  config_version INTEGER, updated_us INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS anchors(
  id TEXT PRIMARY KEY,
  px REAL NOT NULL, py REAL NOT NULL, pz REAL NOT NULL,
  qw REAL NOT NULL, qx REAL NOT NULL, qy REAL NOT NULL, qz REAL NOT NULL,
  payload BLOB NOT NULL,
  owner TEXT NOT NULL,
  version INTEGER NOT NULL CHECK (version >= 1),
  deleted INTEGER NOT NULL,
  updated_us INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS sessions(
  id INTEGER PRIMARY KEY,
  device_id TEXT NOT NULL,
  started_us INTEGER NOT NULL,
  ended_us INTEGER NOT NULL DEFAULT 0,
  map_version INTEGER NOT NULL,
  recorded INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS map_segments(
  id INTEGER PRIMARY KEY,
  session_id INTEGER NOT NULL,
  device_id TEXT NOT NULL,
  state INTEGER NOT NULL CHECK (state IN (0, 1, 2)),
  last_chunk INTEGER NOT NULL,
  weight REAL NOT NULL,
  created_us INTEGER NOT NULL,
  updated_us INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS map_contributions(
  segment_id INTEGER NOT NULL REFERENCES map_segments(id),
  ix INTEGER NOT NULL, iy INTEGER NOT NULL,
  n REAL NOT NULL, c REAL NOT NULL, s REAL NOT NULL,
  mag REAL NOT NULL, mag2 REAL NOT NULL, inc REAL NOT NULL, inc2 REAL NOT NULL,
  w0 REAL NOT NULL, w1 REAL NOT NULL, w2 REAL NOT NULL, w3 REAL NOT NULL,
  w4 REAL NOT NULL, w5 REAL NOT NULL, w6 REAL NOT NULL, w7 REAL NOT NULL,
  PRIMARY KEY (segment_id, ix, iy)) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS map_contributions_cell ON map_contributions(ix, iy);
CREATE TABLE IF NOT EXISTS map_cells(
  ix INTEGER NOT NULL, iy INTEGER NOT NULL,
  n REAL NOT NULL, c REAL NOT NULL, s REAL NOT NULL,
  mag REAL NOT NULL, mag2 REAL NOT NULL, inc REAL NOT NULL, inc2 REAL NOT NULL,
  w0 REAL NOT NULL, w1 REAL NOT NULL, w2 REAL NOT NULL, w3 REAL NOT NULL,
  w4 REAL NOT NULL, w5 REAL NOT NULL, w6 REAL NOT NULL, w7 REAL NOT NULL,
  sessions INTEGER NOT NULL,
  PRIMARY KEY (ix, iy)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS map_versions(
  version INTEGER PRIMARY KEY,
  created_us INTEGER NOT NULL,
  cells INTEGER NOT NULL,
  total_weight REAL NOT NULL);
CREATE TABLE IF NOT EXISTS map_snapshots(
  version INTEGER PRIMARY KEY,
  data BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS recordings(
  session_id INTEGER PRIMARY KEY,
  device_id TEXT NOT NULL,
  config TEXT NOT NULL,
  map_version INTEGER NOT NULL,
  started_us INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS recording_chunks(
  session_id INTEGER NOT NULL,
  chunk INTEGER NOT NULL,
  data BLOB NOT NULL,
  PRIMARY KEY (session_id, chunk));
)SQL";

// Schema version 2: segments of other gateways' sessions (map sharing over MQTT bridges).
// A map_segments row with a map_remote row is another gateway's segment: origin is that
// gateway, origin_segment/origin_session its ids, revision the newest state applied here.
constexpr const char *kSchema2 = R"SQL(
CREATE TABLE IF NOT EXISTS map_remote(
  segment_id INTEGER PRIMARY KEY REFERENCES map_segments(id),
  origin TEXT NOT NULL,
  origin_segment INTEGER NOT NULL,
  origin_session INTEGER NOT NULL,
  revision INTEGER NOT NULL,
  UNIQUE (origin, origin_segment));
)SQL";

// Schema version 3: device calibrations, the residual hard iron a session's map observations
// showed (Estimator::platform_bias, fit_hard_iron), per device and platform calibration state.
// device_id is the full device (sub-devices "ID:N" are phones of their own); no foreign key,
// since sub-devices have no devices row.
constexpr const char *kSchema3 = R"SQL(
CREATE TABLE IF NOT EXISTS device_calibrations(
  device_id TEXT NOT NULL,
  slot INTEGER NOT NULL,
  pb_x REAL NOT NULL, pb_y REAL NOT NULL, pb_z REAL NOT NULL,
  b_x REAL NOT NULL, b_y REAL NOT NULL, b_z REAL NOT NULL,
  observations REAL NOT NULL,
  updated_us INTEGER NOT NULL,
  PRIMARY KEY (device_id, slot));
)SQL";

// Schema version 4: the device calibrations other gateways fitted (DeviceCalibrations over MQTT),
// by origin gateway and device, with the origin's revision of that state.
constexpr const char *kSchema4 = R"SQL(
CREATE TABLE IF NOT EXISTS remote_calibrations(
  origin TEXT NOT NULL,
  device_id TEXT NOT NULL,
  slot INTEGER NOT NULL,
  revision INTEGER NOT NULL,
  pb_x REAL NOT NULL, pb_y REAL NOT NULL, pb_z REAL NOT NULL,
  b_x REAL NOT NULL, b_y REAL NOT NULL, b_z REAL NOT NULL,
  observations REAL NOT NULL,
  updated_us INTEGER NOT NULL,
  PRIMARY KEY (origin, device_id, slot));
)SQL";

// Schema version 5: since when each calibration's residual holds (DeviceCalibration::since_us),
// so that between gateways a newer residual wins over an older one it differs from, instead of
// being averaged with it. Rows from before have 0: not known.
constexpr const char *kSchema5Tables[] = {"device_calibrations", "remote_calibrations"};
constexpr const char *kSchema5Column = "since_us INTEGER NOT NULL DEFAULT 0";

constexpr int kSchemaVersion = 5;

// ids of cached statements
enum : int {
	q_meta_get,
	q_meta_set,
	q_dev_add,
	q_dev_by_token,
	q_dev_by_id,
	q_dev_revoke,
	q_dev_all,
	q_dev_weight,
	q_cal_del,
	q_cal_put,
	q_cal_all,
	q_rcal_del,
	q_rcal_put,
	q_rcal_all,
	q_beacon_put,
	q_beacon_all,
	q_health_put,
	q_health_all,
	q_anchor_put,
	q_anchor_all,
	q_row_put,
	q_row_del,
	q_cell_put,
	q_cell_del,
	q_seg_put,
	q_remote_put,
	q_ver_put,
	q_snap_put,
	q_snap_get,
	q_sess_max,
	q_sess_put,
	q_sess_end,
	q_rec_put,
	q_rec_chunk,
	q_rec_get,
	q_rec_chunks,
	q_rec_all,
	q_count
};

void random_bytes(std::uint8_t *p, std::size_t n)
{
	while (n > 0) {
		const ssize_t r = getrandom(p, n, 0);
		if (r < 0) {
			if (errno == EINTR) {
				continue;
			}
			throw StoreError(std::string("getrandom: ") + std::strerror(errno));
		}
		p += r;
		n -= static_cast<std::size_t>(r);
	}
}

std::string hex(const std::uint8_t *p, std::size_t n)
{
	static const char *d = "0123456789abcdef";
	std::string s;
	s.reserve(2 * n);
	for (std::size_t i = 0; i < n; i++) {
		s += d[p[i] >> 4];
		s += d[p[i] & 15];
	}
	return s;
}

template <class T> void put_le(std::vector<std::uint8_t> &v, T x)
{
	std::uint8_t b[sizeof(T)];
	std::memcpy(b, &x, sizeof(T)); // little-endian hosts (x86-64, ARM) only
	v.insert(v.end(), b, b + sizeof(T));
}

template <class T> T get_le(const std::vector<std::uint8_t> &v, std::size_t &off)
{
	if (off + sizeof(T) > v.size()) {
		throw StoreError("map snapshot: truncated");
	}
	T x;
	std::memcpy(&x, v.data() + off, sizeof(T));
	off += sizeof(T);
	return x;
}

} // namespace

// ---- statements ----------------------------------------------------------------------------

class Store::Stmt
{
      public:
	Stmt(sqlite3 *db, const char *sql) : db_(db), sql_(sql)
	{
		if (sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT, &s_, nullptr) !=
		    SQLITE_OK) {
			throw StoreError(std::string("sqlite: ") + sqlite3_errmsg(db) +
					 " in: " + sql);
		}
	}
	~Stmt()
	{
		sqlite3_finalize(s_);
	}
	Stmt(const Stmt &) = delete;
	Stmt &operator=(const Stmt &) = delete;

	Stmt &reset()
	{
		sqlite3_reset(s_);
		sqlite3_clear_bindings(s_);
		col_ = 0;
		return *this;
	}
	Stmt &bind(std::int64_t v)
	{
		sqlite3_bind_int64(s_, ++col_, v);
		return *this;
	}
	Stmt &bind(double v)
	{
		sqlite3_bind_double(s_, ++col_, v);
		return *this;
	}
	Stmt &bind(const std::string &v)
	{
		sqlite3_bind_text(s_, ++col_, v.data(), static_cast<int>(v.size()),
				  SQLITE_TRANSIENT);
		return *this;
	}
	Stmt &bind_blob(const void *p, std::size_t n)
	{
		sqlite3_bind_blob(s_, ++col_, n ? p : "", static_cast<int>(n), SQLITE_TRANSIENT);
		return *this;
	}
	/// @return true for a row, false when done
	bool step()
	{
		const int rc = sqlite3_step(s_);
		if (rc == SQLITE_ROW) {
			return true;
		}
		if (rc == SQLITE_DONE) {
			return false;
		}
		throw StoreError(std::string("sqlite: ") + sqlite3_errmsg(db_) + " in: " + sql_);
	}
	void run()
	{
		while (step()) {
		}
		reset();
	}
	std::int64_t i64(int c) const
	{
		return sqlite3_column_int64(s_, c);
	}
	double dbl(int c) const
	{
		return sqlite3_column_double(s_, c);
	}
	std::string text(int c) const
	{
		const unsigned char *t = sqlite3_column_text(s_, c);
		return t ? std::string(reinterpret_cast<const char *>(t),
				       static_cast<std::size_t>(sqlite3_column_bytes(s_, c)))
			 : std::string();
	}
	std::vector<std::uint8_t> blob(int c) const
	{
		const auto *p = static_cast<const std::uint8_t *>(sqlite3_column_blob(s_, c));
		const int n = sqlite3_column_bytes(s_, c);
		return p ? std::vector<std::uint8_t>(p, p + n) : std::vector<std::uint8_t>();
	}

      private:
	sqlite3 *db_;
	const char *sql_;
	sqlite3_stmt *s_ = nullptr;
	int col_ = 0;
};

Store::Stmt &Store::stmt(int id, const char *sql)
{
	if (cache_.size() < static_cast<std::size_t>(q_count)) {
		cache_.resize(q_count);
	}
	auto &p = cache_[static_cast<std::size_t>(id)];
	if (!p) {
		p = std::make_unique<Stmt>(db_, sql);
	}
	return p->reset();
}

// ---- helpers ---------------------------------------------------------------------------------

bool is_device_or_sub(const std::string &id, const std::string &name)
{
	return name == id || (name.size() > id.size() + 1 && name.compare(0, id.size(), id) == 0 &&
			      name[id.size()] == ':');
}

bool valid_device_id(const std::string &id)
{
	if (id.empty() || id.size() > 24) {
		return false;
	}
	for (char ch : id) {
		const bool ok = (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') ||
				(ch >= '0' && ch <= '9') || ch == '.' || ch == '_' || ch == '-';
		if (!ok) {
			return false;
		}
	}
	return true;
}

std::string token_digest(const std::string &token)
{
	std::uint8_t md[EVP_MAX_MD_SIZE];
	unsigned int n = 0;
	if (EVP_Digest(token.data(), token.size(), md, &n, EVP_sha256(), nullptr) != 1) {
		throw StoreError("SHA-256 failed");
	}
	return hex(md, n);
}

std::uint64_t now_us()
{
	timespec ts{};
	clock_gettime(CLOCK_REALTIME, &ts);
	return static_cast<std::uint64_t>(ts.tv_sec) * 1000000u +
	       static_cast<std::uint64_t>(ts.tv_nsec / 1000);
}

// Snapshot blob: "LSM1", u64 version, f64 cell_m, i32 levels, u32 count, then per cell
// i32 ix, i32 iy, 7 × f64 (n c s mag mag2 inc inc2), u8 sectors, u32 sessions.
std::vector<std::uint8_t> encode_map(const MagMap &m)
{
	std::vector<std::uint8_t> v = {'L', 'S', 'M', '1'};
	const auto e = m.entries();
	put_le<std::uint64_t>(v, m.version());
	put_le<double>(v, m.params().cell_m);
	put_le<std::int32_t>(v, m.params().levels);
	put_le<std::uint32_t>(v, static_cast<std::uint32_t>(e.size()));
	for (const auto &x : e) {
		put_le<std::int32_t>(v, x.ix);
		put_le<std::int32_t>(v, x.iy);
		for (double d : {x.cell.n, x.cell.c, x.cell.s, x.cell.mag, x.cell.mag2, x.cell.inc,
				 x.cell.inc2}) {
			put_le<double>(v, d);
		}
		put_le<std::uint8_t>(v, x.cell.sectors);
		put_le<std::uint32_t>(v, x.cell.sessions);
	}
	// the device calibrations, a trailer that older snapshots do not have
	put_le<std::uint32_t>(v, static_cast<std::uint32_t>(m.calibrations().size()));
	for (const auto &c : m.calibrations()) {
		for (double d : {c.platform_bias[0], c.platform_bias[1], c.platform_bias[2],
				 c.hard_iron[0], c.hard_iron[1], c.hard_iron[2], c.observations}) {
			put_le<double>(v, d);
		}
	}
	// and, after them, whose each calibration is (a second trailer: the blobs of schema 3
	// end before it)
	for (const auto &c : m.calibrations()) {
		put_le<std::uint16_t>(v, static_cast<std::uint16_t>(c.device.size()));
		v.insert(v.end(), c.device.begin(), c.device.end());
	}
	return v;
}

MagMap decode_map(const std::vector<std::uint8_t> &v)
{
	if (v.size() < 4 || std::memcmp(v.data(), "LSM1", 4) != 0) {
		throw StoreError("map snapshot: not a snapshot");
	}
	std::size_t off = 4;
	const auto version = get_le<std::uint64_t>(v, off);
	MagMap::Params p;
	p.cell_m = get_le<double>(v, off);
	p.levels = get_le<std::int32_t>(v, off);
	if (!(p.cell_m > 0) || p.levels < 1 || p.levels > 12) {
		throw StoreError("map snapshot: bad parameters");
	}
	const auto count = get_le<std::uint32_t>(v, off);
	MagMap m(p);
	for (std::uint32_t i = 0; i < count; i++) {
		const auto ix = get_le<std::int32_t>(v, off);
		const auto iy = get_le<std::int32_t>(v, off);
		MagCell c;
		c.n = get_le<double>(v, off);
		c.c = get_le<double>(v, off);
		c.s = get_le<double>(v, off);
		c.mag = get_le<double>(v, off);
		c.mag2 = get_le<double>(v, off);
		c.inc = get_le<double>(v, off);
		c.inc2 = get_le<double>(v, off);
		c.sectors = get_le<std::uint8_t>(v, off);
		c.sessions = get_le<std::uint32_t>(v, off);
		m.put(ix, iy, c);
	}
	if (off < v.size()) {
		std::vector<DeviceCalibration> cals;
		const auto ncal = get_le<std::uint32_t>(v, off);
		for (std::uint32_t i = 0; i < ncal; i++) {
			DeviceCalibration c;
			for (double &d : c.platform_bias) {
				d = get_le<double>(v, off);
			}
			for (double &d : c.hard_iron) {
				d = get_le<double>(v, off);
			}
			c.observations = get_le<double>(v, off);
			cals.push_back(c);
		}
		// whose they are: a second trailer (the snapshots of schema 3 end before it), whole
		// once it starts
		if (off < v.size()) {
			for (auto &c : cals) {
				const auto len = get_le<std::uint16_t>(v, off);
				if (len > v.size() - off) {
					throw StoreError("map snapshot: truncated");
				}
				c.device.assign(reinterpret_cast<const char *>(v.data() + off),
						len);
				off += len;
			}
		}
		for (const auto &c : cals) {
			m.add_calibration(c);
		}
	}
	if (off != v.size()) {
		throw StoreError("map snapshot: trailing bytes");
	}
	m.set_version(version);
	return m;
}

// ---- Store -----------------------------------------------------------------------------------

Store::Store(const std::string &path, Mode mode, bool synchronous_full) : path_(path)
{
	int flags = SQLITE_OPEN_NOMUTEX;
	switch (mode) {
	case Mode::create:
		flags |= SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE;
		break;
	case Mode::existing:
		flags |= SQLITE_OPEN_READWRITE;
		break;
	case Mode::read_only:
		flags |= SQLITE_OPEN_READONLY;
		break;
	}
	if (sqlite3_open_v2(path.c_str(), &db_, flags, nullptr) != SQLITE_OK) {
		const std::string why = db_ ? sqlite3_errmsg(db_) : "out of memory";
		sqlite3_close(db_);
		db_ = nullptr;
		throw StoreError(path + ": cannot open: " + why);
	}
	sqlite3_busy_timeout(db_, 5000);
	sqlite3_extended_result_codes(db_, 1);
	try {
		if (mode != Mode::read_only) {
			exec("PRAGMA journal_mode=WAL");
			exec(synchronous_full ? "PRAGMA synchronous=FULL"
					      : "PRAGMA synchronous=NORMAL");
		}
		exec("PRAGMA foreign_keys=ON");
		if (mode == Mode::create) {
			migrate();
		} else {
			const auto v = meta("schema_version");
			if (!v) {
				throw StoreError(path +
						 ": not a lodestone store (no schema_version)");
			}
			if (*v != std::to_string(kSchemaVersion)) {
				throw StoreError(path + ": store schema version " + *v +
						 " is not supported (this build: " +
						 std::to_string(kSchemaVersion) + ")");
			}
		}
	} catch (...) {
		cache_.clear();
		sqlite3_close(db_);
		db_ = nullptr;
		throw;
	}
}

Store::~Store()
{
	cache_.clear();
	if (db_) {
		sqlite3_close(db_);
	}
}

void Store::exec(const char *sql)
{
	char *err = nullptr;
	if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
		const std::string why = err ? err : sqlite3_errmsg(db_);
		sqlite3_free(err);
		throw StoreError(path_ + ": " + why + " in: " + std::string(sql).substr(0, 60));
	}
}

// Version 5's columns, on tables that lack them (a table that an earlier step just created
// from its own version's schema does).
void Store::schema5()
{
	for (const char *t : kSchema5Tables) {
		sqlite3_stmt *q = nullptr;
		const std::string probe = std::string("SELECT 1 FROM pragma_table_info('") + t +
					  "') WHERE name = 'since_us'";
		if (sqlite3_prepare_v2(db_, probe.c_str(), -1, &q, nullptr) != SQLITE_OK) {
			throw StoreError(path_ + ": " + sqlite3_errmsg(db_) + " in: " + probe);
		}
		const int rc = sqlite3_step(q);
		sqlite3_finalize(q);
		if (rc == SQLITE_DONE) {
			exec((std::string("ALTER TABLE ") + t + " ADD COLUMN " + kSchema5Column)
				     .c_str());
		} else if (rc != SQLITE_ROW) {
			throw StoreError(path_ + ": " + sqlite3_errmsg(db_) + " in: " + probe);
		}
	}
}

void Store::migrate()
{
	begin();
	try {
		exec(kSchema);
		const auto v = meta("schema_version");
		if (!v) {
			exec(kSchema2);
			exec(kSchema3);
			exec(kSchema4);
			schema5();
			set_meta("schema_version", std::to_string(kSchemaVersion));
			set_meta("map_version", "0");
		} else if (*v == "1" || *v == "2" || *v == "3" || *v == "4") {
			// each step adds a table or columns, in order
			const int from = (*v)[0] - '0';
			if (from < 2) {
				exec(kSchema2);
			}
			if (from < 3) {
				exec(kSchema3);
			}
			if (from < 4) {
				exec(kSchema4);
			}
			schema5();
			set_meta("schema_version", std::to_string(kSchemaVersion));
		} else if (*v != std::to_string(kSchemaVersion)) {
			throw StoreError(path_ + ": store schema version " + *v +
					 " is not supported (this build: " +
					 std::to_string(kSchemaVersion) + ")");
		}
		commit();
	} catch (...) {
		rollback();
		throw;
	}
}

void Store::begin()
{
	exec("BEGIN IMMEDIATE");
}

void Store::commit()
{
	exec("COMMIT");
}

void Store::rollback() noexcept
{
	sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
}

std::optional<std::string> Store::meta(const std::string &key)
{
	auto &s = stmt(q_meta_get, "SELECT value FROM meta WHERE key = ?");
	s.bind(key);
	std::optional<std::string> v;
	if (s.step()) {
		v = s.text(0);
	}
	s.reset();
	return v;
}

void Store::set_meta(const std::string &key, const std::string &value)
{
	stmt(q_meta_set, "INSERT INTO meta(key, value) VALUES (?, ?) "
			 "ON CONFLICT(key) DO UPDATE SET value = excluded.value")
		.bind(key)
		.bind(value)
		.run();
}

std::string Store::add_device(const std::string &id, session::Role role)
{
	if (!valid_device_id(id)) {
		throw StoreError("device id '" + id +
				 "': expected 1-24 characters of A-Z a-z 0-9 . _ -");
	}
	if (device(id)) {
		throw StoreError("device '" + id + "' exists");
	}
	std::uint8_t raw[32];
	random_bytes(raw, sizeof(raw));
	std::string token = hex(raw, sizeof(raw));
	stmt(q_dev_add,
	     "INSERT INTO devices(id, token_sha256, role, created_us) VALUES (?, ?, ?, ?)")
		.bind(id)
		.bind(token_digest(token))
		.bind(std::string(session::role_name(role)))
		.bind(static_cast<std::int64_t>(now_us()))
		.run();
	return token;
}

namespace
{
template <class S> Device device_row(const S &s)
{
	Device d;
	d.id = s.text(0);
	session::parse_role(s.text(1), d.role);
	d.created_us = static_cast<std::uint64_t>(s.i64(2));
	d.revoked_us = static_cast<std::uint64_t>(s.i64(3));
	d.weight = s.dbl(4);
	return d;
}
} // namespace

std::optional<Device> Store::device_by_token(const std::string &token)
{
	auto &s =
		stmt(q_dev_by_token, "SELECT id, role, created_us, revoked_us, weight FROM devices "
				     "WHERE token_sha256 = ?");
	s.bind(token_digest(token));
	std::optional<Device> d;
	if (s.step()) {
		d = device_row(s);
	}
	s.reset();
	return d;
}

std::optional<Device> Store::device(const std::string &id)
{
	auto &s = stmt(q_dev_by_id,
		       "SELECT id, role, created_us, revoked_us, weight FROM devices WHERE id = ?");
	s.bind(id);
	std::optional<Device> d;
	if (s.step()) {
		d = device_row(s);
	}
	s.reset();
	return d;
}

bool Store::revoke_device(const std::string &id, std::uint64_t at_us)
{
	stmt(q_dev_revoke, "UPDATE devices SET revoked_us = ? WHERE id = ? AND revoked_us = 0")
		.bind(static_cast<std::int64_t>(at_us))
		.bind(id)
		.run();
	return sqlite3_changes(db_) > 0;
}

std::vector<Device> Store::devices()
{
	auto &s = stmt(q_dev_all,
		       "SELECT id, role, created_us, revoked_us, weight FROM devices ORDER BY id");
	std::vector<Device> v;
	while (s.step()) {
		v.push_back(device_row(s));
	}
	s.reset();
	return v;
}

void Store::set_device_weight(const std::string &id, double w)
{
	stmt(q_dev_weight, "UPDATE devices SET weight = ? WHERE id = ?").bind(w).bind(id).run();
}

namespace
{
// A calibration's columns pb_x, pb_y, pb_z, b_x, b_y, b_z, observations, since_us: bound in
// that order, and read back from column @p c on.
template <class S> S &bind_calibration(S &s, const DeviceCalibration &c)
{
	for (int k = 0; k < 3; k++) {
		s.bind(c.platform_bias[k]);
	}
	for (int k = 0; k < 3; k++) {
		s.bind(c.hard_iron[k]);
	}
	return s.bind(c.observations).bind(static_cast<std::int64_t>(c.since_us));
}
template <class S> DeviceCalibration calibration_row(const S &s, int c, std::string device)
{
	DeviceCalibration d;
	d.device = std::move(device);
	for (int k = 0; k < 3; k++) {
		d.platform_bias[k] = s.dbl(c + k);
		d.hard_iron[k] = s.dbl(c + 3 + k);
	}
	d.observations = s.dbl(c + 6);
	const std::int64_t since = s.i64(c + 7);
	d.since_us = since > 0 ? static_cast<std::uint64_t>(since) : 0;
	return d;
}
} // namespace

void Store::put_device_calibrations(const std::string &device,
				    const std::vector<DeviceCalibration> &cals, std::uint64_t at_us)
{
	stmt(q_cal_del, "DELETE FROM device_calibrations WHERE device_id = ?").bind(device).run();
	std::int64_t slot = 0;
	for (const auto &c : cals) {
		auto &q = stmt(q_cal_put,
			       "INSERT INTO device_calibrations(device_id, slot, pb_x, pb_y, "
			       "pb_z, b_x, b_y, b_z, observations, since_us, updated_us) "
			       "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
		bind_calibration(q.bind(device).bind(slot++), c)
			.bind(static_cast<std::int64_t>(at_us))
			.run();
	}
}

std::vector<DeviceCalibration> Store::device_calibrations()
{
	auto &s = stmt(q_cal_all,
		       "SELECT device_id, pb_x, pb_y, pb_z, b_x, b_y, b_z, observations, since_us "
		       "FROM device_calibrations ORDER BY device_id, slot");
	std::vector<DeviceCalibration> v;
	while (s.step()) {
		v.push_back(calibration_row(s, 1, s.text(0)));
	}
	s.reset();
	return v;
}

void Store::put_remote_calibrations(const std::string &origin, const std::string &device,
				    std::uint64_t revision,
				    const std::vector<DeviceCalibration> &cals, std::uint64_t at_us)
{
	stmt(q_rcal_del, "DELETE FROM remote_calibrations WHERE origin = ? AND device_id = ?")
		.bind(origin)
		.bind(device)
		.run();
	std::int64_t slot = 0;
	for (const auto &c : cals) {
		auto &q =
			stmt(q_rcal_put,
			     "INSERT INTO remote_calibrations(origin, device_id, slot, revision, "
			     "pb_x, pb_y, pb_z, b_x, b_y, b_z, observations, since_us, updated_us) "
			     "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
		q.bind(origin).bind(device).bind(slot++).bind(static_cast<std::int64_t>(revision));
		bind_calibration(q, c).bind(static_cast<std::int64_t>(at_us)).run();
	}
}

std::vector<RemoteCalibration> Store::remote_calibrations()
{
	auto &s = stmt(
		q_rcal_all,
		"SELECT origin, device_id, revision, pb_x, pb_y, pb_z, b_x, b_y, b_z, "
		"observations, since_us FROM remote_calibrations ORDER BY origin, device_id, slot");
	std::vector<RemoteCalibration> v;
	while (s.step()) {
		RemoteCalibration r;
		r.origin = s.text(0);
		r.revision = static_cast<std::uint64_t>(s.i64(2));
		r.c = calibration_row(s, 3, s.text(1));
		v.push_back(std::move(r));
	}
	s.reset();
	return v;
}

void Store::put_beacon(const lodestone_v1_BeaconInfo &b, std::uint64_t at_us)
{
	stmt(q_beacon_put,
	     "INSERT OR REPLACE INTO beacons(id, x, y, z, tx_antenna_delay, rx_antenna_delay, "
	     "tdma_slot, name, updated_us) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)")
		.bind(static_cast<std::int64_t>(b.id))
		.bind(static_cast<double>(b.position.x))
		.bind(static_cast<double>(b.position.y))
		.bind(static_cast<double>(b.position.z))
		.bind(static_cast<std::int64_t>(b.tx_antenna_delay))
		.bind(static_cast<std::int64_t>(b.rx_antenna_delay))
		.bind(static_cast<std::int64_t>(b.tdma_slot))
		.bind(std::string(b.name))
		.bind(static_cast<std::int64_t>(at_us))
		.run();
}

std::vector<lodestone_v1_BeaconInfo> Store::beacons()
{
	auto &s = stmt(q_beacon_all, "SELECT id, x, y, z, tx_antenna_delay, rx_antenna_delay, "
				     "tdma_slot, name FROM beacons ORDER BY id");
	std::vector<lodestone_v1_BeaconInfo> v;
	while (s.step()) {
		lodestone_v1_BeaconInfo b{};
		b.id = static_cast<std::uint32_t>(s.i64(0));
		b.has_position = true;
		b.position.x = static_cast<float>(s.dbl(1));
		b.position.y = static_cast<float>(s.dbl(2));
		b.position.z = static_cast<float>(s.dbl(3));
		b.tx_antenna_delay = static_cast<std::uint32_t>(s.i64(4));
		b.rx_antenna_delay = static_cast<std::uint32_t>(s.i64(5));
		b.tdma_slot = static_cast<std::uint32_t>(s.i64(6));
		session::copy_str(b.name, sizeof(b.name), s.text(7).c_str());
		v.push_back(b);
	}
	s.reset();
	return v;
}

void Store::put_beacon_health(const lodestone_v1_BeaconHealth &h, std::uint64_t at_us)
{
	stmt(q_health_put,
	     "INSERT OR REPLACE INTO beacon_health(id, uptime_ms, attempts, successes, timeouts, "
	     "rx_errors, resets, temperature_c, voltage_v, config_version, updated_us) "
	     "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)")
		.bind(static_cast<std::int64_t>(h.id))
		.bind(static_cast<std::int64_t>(h.uptime_ms))
		.bind(static_cast<std::int64_t>(h.attempts))
		.bind(static_cast<std::int64_t>(h.successes))
		.bind(static_cast<std::int64_t>(h.timeouts))
		.bind(static_cast<std::int64_t>(h.rx_errors))
		.bind(static_cast<std::int64_t>(h.resets))
		.bind(static_cast<double>(h.temperature_c))
		.bind(static_cast<double>(h.voltage_v))
		.bind(static_cast<std::int64_t>(h.config_version))
		.bind(static_cast<std::int64_t>(at_us))
		.run();
}

std::vector<Store::BeaconHealthRow> Store::beacon_health()
{
	auto &s = stmt(q_health_all,
		       "SELECT id, uptime_ms, attempts, successes, timeouts, rx_errors, resets, "
		       "temperature_c, voltage_v, config_version, updated_us FROM beacon_health "
		       "ORDER BY id");
	std::vector<BeaconHealthRow> v;
	while (s.step()) {
		BeaconHealthRow r{};
		r.health.id = static_cast<std::uint32_t>(s.i64(0));
		r.health.uptime_ms = static_cast<std::uint64_t>(s.i64(1));
		r.health.attempts = static_cast<std::uint32_t>(s.i64(2));
		r.health.successes = static_cast<std::uint32_t>(s.i64(3));
		r.health.timeouts = static_cast<std::uint32_t>(s.i64(4));
		r.health.rx_errors = static_cast<std::uint32_t>(s.i64(5));
		r.health.resets = static_cast<std::uint32_t>(s.i64(6));
		r.health.temperature_c = static_cast<float>(s.dbl(7));
		r.health.voltage_v = static_cast<float>(s.dbl(8));
		r.health.config_version = static_cast<std::uint32_t>(s.i64(9));
		r.updated_us = static_cast<std::uint64_t>(s.i64(10));
		v.push_back(r);
	}
	s.reset();
	return v;
}

void Store::put_anchor(const lodestone_v1_ContentAnchor &a)
{
	stmt(q_anchor_put,
	     "INSERT OR REPLACE INTO anchors(id, px, py, pz, qw, qx, qy, qz, payload, "
	     "owner, version, deleted, updated_us) "
	     "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)")
		.bind(std::string(a.id))
		.bind(static_cast<double>(a.pose.position.x))
		.bind(static_cast<double>(a.pose.position.y))
		.bind(static_cast<double>(a.pose.position.z))
		.bind(static_cast<double>(a.pose.orientation.w))
		.bind(static_cast<double>(a.pose.orientation.x))
		.bind(static_cast<double>(a.pose.orientation.y))
		.bind(static_cast<double>(a.pose.orientation.z))
		.bind_blob(a.payload.bytes, a.payload.size)
		.bind(std::string(a.owner))
		.bind(static_cast<std::int64_t>(a.version))
		.bind(static_cast<std::int64_t>(a.deleted ? 1 : 0))
		.bind(static_cast<std::int64_t>(a.updated_us))
		.run();
}

std::vector<lodestone_v1_ContentAnchor> Store::anchors()
{
	auto &s = stmt(q_anchor_all, "SELECT id, px, py, pz, qw, qx, qy, qz, payload, owner, "
				     "version, deleted, updated_us FROM anchors ORDER BY id");
	std::vector<lodestone_v1_ContentAnchor> v;
	while (s.step()) {
		lodestone_v1_ContentAnchor a{};
		session::copy_str(a.id, sizeof(a.id), s.text(0).c_str());
		a.has_pose = true;
		a.pose.has_position = a.pose.has_orientation = true;
		a.pose.position.x = static_cast<float>(s.dbl(1));
		a.pose.position.y = static_cast<float>(s.dbl(2));
		a.pose.position.z = static_cast<float>(s.dbl(3));
		a.pose.orientation.w = static_cast<float>(s.dbl(4));
		a.pose.orientation.x = static_cast<float>(s.dbl(5));
		a.pose.orientation.y = static_cast<float>(s.dbl(6));
		a.pose.orientation.z = static_cast<float>(s.dbl(7));
		const auto p = s.blob(8);
		a.payload.size = static_cast<pb_size_t>(
			p.size() < sizeof(a.payload.bytes) ? p.size() : sizeof(a.payload.bytes));
		if (a.payload.size) {
			std::memcpy(a.payload.bytes, p.data(), a.payload.size);
		}
		session::copy_str(a.owner, sizeof(a.owner), s.text(9).c_str());
		a.version = static_cast<std::uint32_t>(s.i64(10));
		a.deleted = s.i64(11) != 0;
		a.updated_us = static_cast<std::uint64_t>(s.i64(12));
		v.push_back(a);
	}
	s.reset();
	return v;
}

void Store::apply_map_delta(const session::MapDelta &d, std::uint64_t version, std::size_t cells,
			    double total_weight, std::uint64_t at_us)
{
	if (d.decay != 1.0) {
		// Same IEEE operations as CrowdMap::decay(), so rows stay equal to memory.
		const std::string f = [&] {
			char b[40];
			std::snprintf(b, sizeof(b), "%.17g", d.decay);
			return std::string(b);
		}();
		std::string sql = "UPDATE map_contributions SET n = n * " + f + ", c = c * " + f +
				  ", s = s * " + f + ", mag = mag * " + f + ", mag2 = mag2 * " + f +
				  ", inc = inc * " + f + ", inc2 = inc2 * " + f;
		for (int k = 0; k < 8; k++) {
			sql += ", w" + std::to_string(k) + " = w" + std::to_string(k) + " * " + f;
		}
		exec(sql.c_str());
		char prune[96];
		std::snprintf(prune, sizeof(prune), "DELETE FROM map_contributions WHERE n < %.17g",
			      d.prune_n);
		exec(prune);
	}
	// segments first: rows refer to them
	for (const auto &g : d.segments) {
		stmt(q_seg_put,
		     "INSERT OR REPLACE INTO map_segments(id, session_id, device_id, state, "
		     "last_chunk, weight, created_us, updated_us) "
		     "VALUES (?, ?, ?, ?, ?, ?, ?, ?)")
			.bind(static_cast<std::int64_t>(g.id))
			.bind(static_cast<std::int64_t>(g.session))
			.bind(g.device)
			.bind(static_cast<std::int64_t>(g.state))
			.bind(static_cast<std::int64_t>(g.last_chunk))
			.bind(g.weight)
			.bind(static_cast<std::int64_t>(g.created_us))
			.bind(static_cast<std::int64_t>(g.updated_us))
			.run();
		if (!g.origin.empty()) {
			stmt(q_remote_put,
			     "INSERT OR REPLACE INTO map_remote(segment_id, origin, "
			     "origin_segment, origin_session, revision) VALUES (?, ?, "
			     "?, ?, ?)")
				.bind(static_cast<std::int64_t>(g.id))
				.bind(g.origin)
				.bind(static_cast<std::int64_t>(g.origin_segment))
				.bind(static_cast<std::int64_t>(g.origin_session))
				.bind(static_cast<std::int64_t>(g.revision))
				.run();
		}
	}
	for (const auto &r : d.rows) {
		if (r.erase) {
			stmt(q_row_del, "DELETE FROM map_contributions WHERE segment_id = ? AND ix "
					"= ? AND iy = ?")
				.bind(static_cast<std::int64_t>(r.segment))
				.bind(static_cast<std::int64_t>(session::key_ix(r.key)))
				.bind(static_cast<std::int64_t>(session::key_iy(r.key)))
				.run();
			continue;
		}
		auto &s = stmt(q_row_put, "INSERT OR REPLACE INTO map_contributions VALUES "
					  "(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
		s.bind(static_cast<std::int64_t>(r.segment))
			.bind(static_cast<std::int64_t>(session::key_ix(r.key)))
			.bind(static_cast<std::int64_t>(session::key_iy(r.key)))
			.bind(r.sums.n)
			.bind(r.sums.c)
			.bind(r.sums.s)
			.bind(r.sums.mag)
			.bind(r.sums.mag2)
			.bind(r.sums.inc)
			.bind(r.sums.inc2);
		for (double w : r.sums.sector) {
			s.bind(w);
		}
		s.run();
	}
	for (const auto &c : d.cells) {
		if (c.erase) {
			stmt(q_cell_del, "DELETE FROM map_cells WHERE ix = ? AND iy = ?")
				.bind(static_cast<std::int64_t>(session::key_ix(c.key)))
				.bind(static_cast<std::int64_t>(session::key_iy(c.key)))
				.run();
			continue;
		}
		auto &s =
			stmt(q_cell_put, "INSERT OR REPLACE INTO map_cells VALUES "
					 "(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
		s.bind(static_cast<std::int64_t>(session::key_ix(c.key)))
			.bind(static_cast<std::int64_t>(session::key_iy(c.key)))
			.bind(c.sums.n)
			.bind(c.sums.c)
			.bind(c.sums.s)
			.bind(c.sums.mag)
			.bind(c.sums.mag2)
			.bind(c.sums.inc)
			.bind(c.sums.inc2);
		for (double w : c.sums.sector) {
			s.bind(w);
		}
		s.bind(static_cast<std::int64_t>(c.sessions));
		s.run();
	}
	for (const auto &dv : d.devices) {
		set_device_weight(dv.id, dv.weight);
	}
	if (version == 0) {
		return; // changes towards the next version
	}
	stmt(q_ver_put, "INSERT OR REPLACE INTO map_versions(version, created_us, cells, "
			"total_weight) VALUES (?, ?, ?, ?)")
		.bind(static_cast<std::int64_t>(version))
		.bind(static_cast<std::int64_t>(at_us))
		.bind(static_cast<std::int64_t>(cells))
		.bind(total_weight)
		.run();
	set_meta("map_version", std::to_string(version));
}

std::uint64_t Store::load_map(session::CrowdMap &m)
{
	for (const Device &d : devices()) {
		if (d.weight >= 0) {
			m.load_device(d.id, d.weight);
		}
	}
	{
		Stmt s(db_,
		       "SELECT g.id, g.session_id, g.device_id, g.state, g.last_chunk, "
		       "g.created_us, g.updated_us, r.origin, r.origin_segment, "
		       "r.origin_session, r.revision FROM map_segments g LEFT JOIN map_remote r "
		       "ON r.segment_id = g.id ORDER BY g.id");
		while (s.step()) {
			const auto id = static_cast<std::uint64_t>(s.i64(0));
			const int state = static_cast<int>(s.i64(3));
			m.load_segment(id, static_cast<std::uint64_t>(s.i64(1)), s.text(2), state,
				       static_cast<std::uint32_t>(s.i64(4)),
				       static_cast<std::uint64_t>(s.i64(5)),
				       static_cast<std::uint64_t>(s.i64(6)));
			const std::string origin = s.text(7);
			if (!origin.empty()) {
				m.load_remote(id, origin, static_cast<std::uint64_t>(s.i64(8)),
					      static_cast<std::uint64_t>(s.i64(9)),
					      static_cast<std::uint64_t>(s.i64(10)), state);
			}
		}
	}
	{
		Stmt s(db_,
		       "SELECT segment_id, ix, iy, n, c, s, mag, mag2, inc, inc2, w0, w1, w2, "
		       "w3, w4, w5, w6, w7 FROM map_contributions ORDER BY segment_id, ix, iy");
		while (s.step()) {
			session::CellSums c;
			c.n = s.dbl(3);
			c.c = s.dbl(4);
			c.s = s.dbl(5);
			c.mag = s.dbl(6);
			c.mag2 = s.dbl(7);
			c.inc = s.dbl(8);
			c.inc2 = s.dbl(9);
			for (int k = 0; k < 8; k++) {
				c.sector[k] = s.dbl(10 + k);
			}
			m.load_row(static_cast<std::uint64_t>(s.i64(0)),
				   session::cell_key(static_cast<std::int32_t>(s.i64(1)),
						     static_cast<std::int32_t>(s.i64(2))),
				   c);
		}
	}
	const auto v = meta("map_version");
	return v ? std::stoull(*v) : 0;
}

void Store::put_map_snapshot(std::uint64_t version, const MagMap &m)
{
	const auto blob = encode_map(m);
	stmt(q_snap_put, "INSERT OR REPLACE INTO map_snapshots(version, data) VALUES (?, ?)")
		.bind(static_cast<std::int64_t>(version))
		.bind_blob(blob.data(), blob.size())
		.run();
}

std::optional<MagMap> Store::map_snapshot(std::uint64_t version)
{
	auto &s = stmt(q_snap_get, "SELECT data FROM map_snapshots WHERE version = ?");
	s.bind(static_cast<std::int64_t>(version));
	std::optional<MagMap> m;
	if (s.step()) {
		m = decode_map(s.blob(0));
	}
	s.reset();
	return m;
}

void Store::prune_map_snapshots(std::size_t keep)
{
	const std::string sql =
		"DELETE FROM map_snapshots WHERE version NOT IN (SELECT version FROM map_snapshots "
		"ORDER BY version DESC LIMIT " +
		std::to_string(keep) + ") AND version NOT IN (SELECT map_version FROM recordings)";
	exec(sql.c_str());
}

std::uint64_t Store::max_session_id()
{
	auto &s = stmt(q_sess_max, "SELECT COALESCE(MAX(id), 0) FROM sessions");
	std::uint64_t v = 0;
	if (s.step()) {
		v = static_cast<std::uint64_t>(s.i64(0));
	}
	s.reset();
	return v;
}

void Store::put_session(std::uint64_t id, const std::string &device, std::uint64_t started_us,
			std::uint32_t map_version, bool recorded)
{
	stmt(q_sess_put, "INSERT OR REPLACE INTO sessions(id, device_id, started_us, map_version, "
			 "recorded) VALUES (?, ?, ?, ?, ?)")
		.bind(static_cast<std::int64_t>(id))
		.bind(device)
		.bind(static_cast<std::int64_t>(started_us))
		.bind(static_cast<std::int64_t>(map_version))
		.bind(static_cast<std::int64_t>(recorded ? 1 : 0))
		.run();
}

void Store::end_session(std::uint64_t id, std::uint64_t ended_us)
{
	stmt(q_sess_end, "UPDATE sessions SET ended_us = ? WHERE id = ?")
		.bind(static_cast<std::int64_t>(ended_us))
		.bind(static_cast<std::int64_t>(id))
		.run();
}

void Store::put_recording(std::uint64_t session, const std::string &config,
			  std::uint32_t map_version, std::uint64_t started_us)
{
	stmt(q_rec_put, "INSERT OR REPLACE INTO recordings(session_id, device_id, config, "
			"map_version, started_us) VALUES (?, (SELECT device_id FROM sessions "
			"WHERE id = ?1), ?, ?, ?)")
		.bind(static_cast<std::int64_t>(session))
		.bind(config)
		.bind(static_cast<std::int64_t>(map_version))
		.bind(static_cast<std::int64_t>(started_us))
		.run();
}

void Store::append_recording(std::uint64_t session, std::uint32_t chunk,
			     const std::vector<std::uint8_t> &frames)
{
	stmt(q_rec_chunk,
	     "INSERT OR REPLACE INTO recording_chunks(session_id, chunk, data) VALUES (?, ?, ?)")
		.bind(static_cast<std::int64_t>(session))
		.bind(static_cast<std::int64_t>(chunk))
		.bind_blob(frames.data(), frames.size())
		.run();
}

std::optional<SessionRecording> Store::recording(std::uint64_t session)
{
	auto &s = stmt(q_rec_get, "SELECT device_id, config, map_version, started_us FROM "
				  "recordings WHERE session_id = ?");
	s.bind(static_cast<std::int64_t>(session));
	std::optional<SessionRecording> r;
	if (s.step()) {
		r.emplace();
		r->session = session;
		r->device = s.text(0);
		r->config = s.text(1);
		r->map_version = static_cast<std::uint32_t>(s.i64(2));
		r->started_us = static_cast<std::uint64_t>(s.i64(3));
	}
	s.reset();
	if (!r) {
		return r;
	}
	auto &c = stmt(q_rec_chunks,
		       "SELECT data FROM recording_chunks WHERE session_id = ? ORDER BY chunk");
	c.bind(static_cast<std::int64_t>(session));
	while (c.step()) {
		const auto b = c.blob(0);
		r->frames.insert(r->frames.end(), b.begin(), b.end());
	}
	c.reset();
	return r;
}

std::vector<std::uint64_t> Store::recorded_sessions()
{
	auto &s = stmt(q_rec_all, "SELECT session_id FROM recordings ORDER BY session_id");
	std::vector<std::uint64_t> v;
	while (s.step()) {
		v.push_back(static_cast<std::uint64_t>(s.i64(0)));
	}
	s.reset();
	return v;
}

std::string Store::integrity_check()
{
	Stmt s(db_, "PRAGMA integrity_check");
	std::string out;
	while (s.step()) {
		out += (out.empty() ? "" : "\n") + s.text(0);
	}
	return out;
}

} // namespace lodestone::store
