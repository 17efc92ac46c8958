// owl view PATH: a local web viewer for recordings, pseudo-labels, datasets and training runs.
#include "command.hpp"

#include "view/server.hpp"

#include <fmt/format.h>

#include <cstdio>
#include <cstdlib>
#include <signal.h>
#include <thread>
#include <unistd.h>

using namespace d2e;

static int g_stop_pipe[2] = {-1, -1};

static owl::Command view_cmd{
    "", "view",
    "Serve a read-only web viewer of the recordings, pseudo-labels, datasets and runs under PATH (docs/view.md)",
    [](CLI::App& app) {
      struct Opts {
        std::string path, host = "127.0.0.1", cache;
        int port = 8765;
        bool open = false;
      };
      auto o = std::make_shared<Opts>();
      app.add_option("PATH", o->path,
                     "folder to serve (nothing outside it is served), or one file (only it and the video it "
                     "references are served)")
          ->required()
          ->check(CLI::ExistingPath);
      app.add_option("--port", o->port, "TCP port (0: any free port; one in use is an error, exit 1)")
          ->check(CLI::Range(0, 65535))
          ->capture_default_str();
      app.add_option("--host", o->host,
                     "address to listen on (other than loopback: anyone who can reach it may read PATH)")
          ->capture_default_str();
      app.add_option("--cache-dir", o->cache, "where browser-playable videos are kept (default: a temporary folder)");
      app.add_flag("--open", o->open, "open the page in the default browser (xdg-open)");
      return [o] {
        view::ServerOptions so;
        so.root = o->path;
        so.host = o->host;
        so.port = o->port;
        so.cache_dir = o->cache;
        // Ctrl-C / SIGTERM / SIGHUP stop the server: the handler writes to a pipe, a thread reads it
        // and calls stop() (which is not async-signal-safe). A handler, not sigwait: libraries may
        // have started threads of their own that would not block the signals.
        if (pipe(g_stop_pipe) != 0) throw std::runtime_error("cannot create a pipe");
        struct sigaction sa {};
        sa.sa_handler = [](int) {
          char c = 1;
          (void)!write(g_stop_pipe[1], &c, 1);
        };
        sigemptyset(&sa.sa_mask);
        for (int sig : {SIGINT, SIGTERM, SIGHUP}) sigaction(sig, &sa, nullptr);
        view::Server server(so);
        server.bind();
        std::fprintf(stdout, "owl view: serving %s at %s (Ctrl-C stops)\n", o->path.c_str(), server.url().c_str());
        std::fflush(stdout);
        std::thread waiter([&server] {
          char c;
          (void)!read(g_stop_pipe[0], &c, 1);
          server.stop();
        });
        if (o->open) {
          std::string cmd = fmt::format("xdg-open '{}' >/dev/null 2>&1 &", server.url());
          if (std::system(cmd.c_str()) != 0) std::fprintf(stderr, "owl view: could not start a browser\n");
        }
        server.run();
        char c = 0;
        (void)!write(g_stop_pipe[1], &c, 1);  // the listener ended on its own: release the waiter
        waiter.join();
        std::fprintf(stdout, "owl view: stopped\n");
        return 0;
      };
    }};
