// The fleet's map server (docs/fleet.md, "Map server"): watches a map store and publishes its
// nodes' views (TMND payloads, unchanged) and the robots' state (TMFR) into a relay room as map
// updates, its own relay on 127.0.0.1 or an external one. A viewer joining later gets a snapshot
// of every node's current view first, then the deltas (the relay's map rule, docs/relay.md). Its
// own relay also answers region queries over HTTP (GET /fleet/nodes, /fleet/node/IX_IY,
// /fleet/robots, with the room's token).
//
// One thread polls the store (ChangesSince every poll_period, at most max_nodes_per_poll nodes
// read per poll; the rest wait for the next), another reads the relay's requests for snapshots.
// The store is opened by the server itself (its own connection): the workers never wait for it.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include "telemesh/core/expected.hpp"

namespace telemesh::fleet {

struct MapServerConfig {
  std::string store;  // a SQLite file or redis://... (opened by the server)
  // Empty: start a relay on 127.0.0.1:`port` (0 = a free port) serving `web_root`; else publish
  // to this relay room URL (ws://host:port/room/NAME, tcp://..., ?token=T).
  std::string relay_url;
  std::uint16_t port = 0;
  std::string room = "fleet";
  std::string token;     // the room's token (own relay: empty = a random one)
  std::string web_root;  // own relay: the web viewer's folder (empty: none)
  std::chrono::milliseconds poll_period{100};
  std::size_t max_nodes_per_poll = 256;  // node views read from the store per poll at most
  // A node sent less than this long ago waits until then (and goes once, as it is then): a robot
  // passing by refreshes a node's view every few scans, and viewers decode each one.
  std::chrono::milliseconds min_node_interval{2000};
  double robots_hz = 5;  // robots' state messages per second
  std::chrono::milliseconds connect_timeout{10000};
};

// What the server has sent so far (a snapshot of counters).
struct MapServerCounters {
  std::uint64_t messages = 0, bytes = 0;
  std::uint64_t node_updates = 0;  // node views sent as deltas
  std::uint64_t snapshots = 0;     // snapshots sent (one per joining viewer)
  std::uint64_t snapshot_nodes = 0;
  std::uint64_t robot_states = 0;  // TMFR messages
  std::uint64_t nodes = 0;         // nodes whose view has been sent (what a snapshot holds)
  std::uint64_t polls = 0;
  std::uint64_t http_requests = 0;
};

class MapServer {
 public:
  // Opens the store, starts the relay (or connects to `relay_url`) and the server's threads.
  // Errors name the store, the port or the URL.
  static Expected<std::unique_ptr<MapServer>> Start(const MapServerConfig& config);
  ~MapServer();  // stops the threads, closes the connection, stops an own relay
  MapServer(const MapServer&) = delete;
  MapServer& operator=(const MapServer&) = delete;

  // Waits until every store change made before this call has been sent (or `timeout`); true
  // when it was and the connection has written it.
  bool Flush(std::chrono::milliseconds timeout);

  // Own relay: the web viewer's page (http://127.0.0.1:PORT/?room=...&token=...&mode=map); an
  // external relay: the room URL without its token.
  std::string viewer_url() const;
  std::uint16_t port() const;  // own relay's port (0 with an external relay)
  std::string token() const;
  MapServerCounters counters() const;
  // The error that ended the connection to the relay or the store's polling (empty while fine).
  std::string error() const;

  struct Impl;

 private:
  explicit MapServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace telemesh::fleet
