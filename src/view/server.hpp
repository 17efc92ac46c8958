// `owl view`: a local, read-only web viewer for the files under one folder (PATH).
//
//   d2e::view::ServerOptions o;  o.root = "recordings/";
//   d2e::view::Server s(o);
//   int port = s.bind();          // o.port, or any free port when it is 0
//   s.run();                      // serves until stop() (from another thread)
//
// Routes (GET and HEAD only; every path parameter is relative to PATH, see paths.hpp):
//   /                        the page (src/view/web, compiled in); /static/NAME its files
//   /api/config              {"root", "default", "version"}
//   /api/list?path=DIR       the folder (datasets.hpp list_json)
//   /api/recording?path=F    one recording: mcap info, topics with timeline bins, video (recording.hpp)
//   /api/events?path=F&from=NS&to=NS[&topics=a,b][&limit=N]   events of a window on the pts axis
//   /api/video_info?path=F   a recording's (or a video file's) video as the browser gets it:
//                            {"url","start_ns","transcoded","codec","width","height"} (converts on first use)
//   /api/video?path=F        that MP4 (range requests)
//   /api/frame?path=V&pts_ns=T[&width=W]   one frame of a video as JPEG (thumbnails)
//   /api/compare?gt=F&pred=G[&bin_ms=50]   `owl idm eval` metrics of a pair
//   /api/run?path=metrics.jsonl[&offset=B] training-run records from byte B on
//   /api/fsl?path=DIR, /api/fsl/sequence?path=DIR&index=I   an FSL dataset
//   /api/event_dataset?path=DIR  an event dataset (`owl data events`): meta, episodes, their recordings
//   /api/labels[?path=F]     the .mcap files anywhere under PATH but F ("compare with…")
//   /files/REL               a file as it is (range requests)
// Errors are JSON {"error","status"}: 400 bad parameter (or not a regular file), 403 outside PATH
// (or a foreign Host header), 404 missing, 405 not GET/HEAD, 408 request head too slow, 413 a
// request with a body, 416 bad range, 422 a file that cannot be read as asked, 431 request head
// too large; the server keeps running. Connections are read by front.hpp's Front (limits there).
#pragma once

#include <cstddef>
#include <filesystem>
#include <memory>
#include <string>

namespace d2e::view {

struct ServerOptions {
  std::filesystem::path root;       // folder (or one file) to serve
  std::string host = "127.0.0.1";   // address to bind
  int port = 8765;                  // 0: any free port
  std::filesystem::path cache_dir;  // playable videos (empty: a temporary folder, removed at exit)
  int threads = 32;                 // worker threads
  int head_timeout_ms = 10000;      // a request head (request line and headers) must arrive within this
  size_t max_connections = 512;     // open at once; beyond, the oldest waiting for a request is closed
};

class Server {
 public:
  explicit Server(ServerOptions options);  // throws d2e::Error when root cannot be served
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  int bind();  // returns the port; throws d2e::Error when the address cannot be bound
  void run();  // blocks until stop()
  void stop();
  int port() const;
  std::string url() const;  // http://HOST:PORT/

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace d2e::view
