/* Types of the shared serial-link vectors (build/host/vectors.inc). */
#ifndef VECTORS_H
#define VECTORS_H

#include <stdint.h>

typedef struct {
	const char *name;
	uint8_t count;
	uint8_t is_array;
	const int64_t *v;
} vec_field_t;

typedef struct {
	const char *name;
	uint8_t type;
	uint8_t seq;
	const vec_field_t *fields;
	uint8_t nfields;
	const uint8_t *bytes;
	uint16_t size;
} vec_frame_t;

typedef struct {
	const char *name;
	const uint8_t *bytes;
	uint16_t size;
	uint8_t nak_order;
	uint8_t nak_code;
} vec_rejected_t;

typedef struct {
	uint32_t frames_ok, crc_errors, garbage_bytes, length_errors;
	uint32_t type_errors;
} vec_counters_t;

typedef struct {
	const char *name;
	const uint8_t *bytes;
	uint16_t size;
	const uint8_t *const *frames;
	uint8_t nframes;
	vec_counters_t c;
	uint8_t pending;
} vec_stream_t;

#endif
