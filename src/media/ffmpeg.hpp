// Internal to d2e's FFmpeg users (media, capture, view): not part of an API.
// libavformat and libavcodec, loaded when first used. Linked the ordinary way, the two pull ~130
// shared objects into every program at start-up (~60-110 ms of loading on this VM), also into
// `owl` commands that never touch a video (owl data fsl, owl mcap info). Here a program links only
// libavutil and libswscale; the functions of libavcodec/libavformat that d2e calls go through a table
// that dlopen()s them on the first call, and a missing library is a MediaError naming it.
// Include this header instead of <libavcodec/avcodec.h> and <libavformat/avformat.h>: each name below
// is a macro for its table entry. A function missing from the list is an undefined symbol at link
// time, so the list stays complete; add it in the two places below.
#pragma once

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavcodec/bsf.h>
#include <libavformat/avformat.h>
#include <libavformat/avio.h>
}

#define D2E_FFMPEG_FUNCTIONS(X)       \
  X(av_new_packet)                    \
  X(av_packet_alloc)                  \
  X(av_packet_free)                   \
  X(av_packet_rescale_ts)             \
  X(av_packet_unref)                  \
  X(avcodec_alloc_context3)           \
  X(avcodec_find_decoder)             \
  X(avcodec_find_encoder_by_name)     \
  X(avcodec_flush_buffers)            \
  X(avcodec_free_context)             \
  X(avcodec_get_name)                 \
  X(avcodec_open2)                    \
  X(avcodec_parameters_copy)          \
  X(avcodec_parameters_from_context)  \
  X(avcodec_parameters_to_context)    \
  X(avcodec_profile_name)             \
  X(avcodec_receive_frame)            \
  X(avcodec_receive_packet)           \
  X(avcodec_send_frame)               \
  X(avcodec_send_packet)              \
  X(av_find_best_stream)              \
  X(av_index_search_timestamp)        \
  X(av_interleaved_write_frame)       \
  X(av_read_frame)                    \
  X(av_seek_frame)                    \
  X(av_write_frame)                   \
  X(av_write_trailer)                 \
  X(avformat_alloc_context)           \
  X(avformat_alloc_output_context2)   \
  X(avformat_close_input)             \
  X(avformat_find_stream_info)        \
  X(avformat_free_context)            \
  X(avformat_index_get_entries_count) \
  X(avformat_index_get_entry)         \
  X(avformat_new_stream)              \
  X(avformat_open_input)              \
  X(avformat_query_codec)             \
  X(avformat_seek_file)               \
  X(avformat_write_header)            \
  X(avio_alloc_context)               \
  X(avio_closep)                      \
  X(avio_context_free)                \
  X(avio_feof)                        \
  X(avio_open)                        \
  X(avio_seek)

namespace d2e::media {

// The loaded functions.
struct FfmpegApi {
#define D2E_FFMPEG_DECLARE(name) decltype(&::name) name = nullptr;
  D2E_FFMPEG_FUNCTIONS(D2E_FFMPEG_DECLARE)
#undef D2E_FFMPEG_DECLARE
};

// Loads libavformat and libavcodec (of the major versions d2e was built against) on the first call,
// thread-safe; throws MediaError when a library or a function cannot be loaded.
const FfmpegApi& ffmpeg();

}  // namespace d2e::media

#ifndef D2E_FFMPEG_NO_MACROS
#define av_new_packet (::d2e::media::ffmpeg().av_new_packet)
#define av_packet_alloc (::d2e::media::ffmpeg().av_packet_alloc)
#define av_packet_free (::d2e::media::ffmpeg().av_packet_free)
#define av_packet_rescale_ts (::d2e::media::ffmpeg().av_packet_rescale_ts)
#define av_packet_unref (::d2e::media::ffmpeg().av_packet_unref)
#define avcodec_alloc_context3 (::d2e::media::ffmpeg().avcodec_alloc_context3)
#define avcodec_find_decoder (::d2e::media::ffmpeg().avcodec_find_decoder)
#define avcodec_find_encoder_by_name (::d2e::media::ffmpeg().avcodec_find_encoder_by_name)
#define avcodec_flush_buffers (::d2e::media::ffmpeg().avcodec_flush_buffers)
#define avcodec_free_context (::d2e::media::ffmpeg().avcodec_free_context)
#define avcodec_get_name (::d2e::media::ffmpeg().avcodec_get_name)
#define avcodec_open2 (::d2e::media::ffmpeg().avcodec_open2)
#define avcodec_parameters_copy (::d2e::media::ffmpeg().avcodec_parameters_copy)
#define avcodec_parameters_from_context (::d2e::media::ffmpeg().avcodec_parameters_from_context)
#define avcodec_parameters_to_context (::d2e::media::ffmpeg().avcodec_parameters_to_context)
#define avcodec_profile_name (::d2e::media::ffmpeg().avcodec_profile_name)
#define avcodec_receive_frame (::d2e::media::ffmpeg().avcodec_receive_frame)
#define avcodec_receive_packet (::d2e::media::ffmpeg().avcodec_receive_packet)
#define avcodec_send_frame (::d2e::media::ffmpeg().avcodec_send_frame)
#define avcodec_send_packet (::d2e::media::ffmpeg().avcodec_send_packet)
#define av_find_best_stream (::d2e::media::ffmpeg().av_find_best_stream)
#define av_index_search_timestamp (::d2e::media::ffmpeg().av_index_search_timestamp)
#define av_interleaved_write_frame (::d2e::media::ffmpeg().av_interleaved_write_frame)
#define av_read_frame (::d2e::media::ffmpeg().av_read_frame)
#define av_seek_frame (::d2e::media::ffmpeg().av_seek_frame)
#define av_write_frame (::d2e::media::ffmpeg().av_write_frame)
#define av_write_trailer (::d2e::media::ffmpeg().av_write_trailer)
#define avformat_alloc_context (::d2e::media::ffmpeg().avformat_alloc_context)
#define avformat_alloc_output_context2 (::d2e::media::ffmpeg().avformat_alloc_output_context2)
#define avformat_close_input (::d2e::media::ffmpeg().avformat_close_input)
#define avformat_find_stream_info (::d2e::media::ffmpeg().avformat_find_stream_info)
#define avformat_free_context (::d2e::media::ffmpeg().avformat_free_context)
#define avformat_index_get_entries_count (::d2e::media::ffmpeg().avformat_index_get_entries_count)
#define avformat_index_get_entry (::d2e::media::ffmpeg().avformat_index_get_entry)
#define avformat_new_stream (::d2e::media::ffmpeg().avformat_new_stream)
#define avformat_open_input (::d2e::media::ffmpeg().avformat_open_input)
#define avformat_query_codec (::d2e::media::ffmpeg().avformat_query_codec)
#define avformat_seek_file (::d2e::media::ffmpeg().avformat_seek_file)
#define avformat_write_header (::d2e::media::ffmpeg().avformat_write_header)
#define avio_alloc_context (::d2e::media::ffmpeg().avio_alloc_context)
#define avio_closep (::d2e::media::ffmpeg().avio_closep)
#define avio_context_free (::d2e::media::ffmpeg().avio_context_free)
#define avio_feof (::d2e::media::ffmpeg().avio_feof)
#define avio_open (::d2e::media::ffmpeg().avio_open)
#define avio_seek (::d2e::media::ffmpeg().avio_seek)
// Header-inline FFmpeg functions that call a function above, as macros over the table entry (their
// inline bodies would reference the library symbol).
#define avio_tell(s) avio_seek((s), 0, SEEK_CUR)
#endif
