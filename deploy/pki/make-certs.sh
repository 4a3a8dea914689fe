#!/usr/bin/env bash
# Creates the fleet CA (once) and one certificate per node, for [zenoh.tls] (mutual TLS).
#
#   deploy/pki/make-certs.sh DIR NAME [NAME ...]
#
# DIR gets ca.pem + ca.key (created if missing; keep ca.key offline) and, per NAME,
# NAME.pem + NAME.key. NAME is the certificate's common name, the node's identity in access
# rules: agent.<robot>, robot.<robot> (the robot stack), station.<station>, router.<name>,
# dashboard.<name>. Keys are EC P-256 (PKCS#8); certificates carry extendedKeyUsage
# serverAuth+clientAuth (every node both listens and connects).
#
# Environment: SAN (default "DNS:localhost,IP:127.0.0.1") — the addresses others dial this
# node at, checked when `verify_name = true`; DAYS (default 825) — validity. An existing
# NAME.pem is kept unless FORCE=1.
set -euo pipefail

if [ $# -lt 2 ]; then
  sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'
  exit 2
fi
dir=$1
shift
san=${SAN:-DNS:localhost,IP:127.0.0.1}
days=${DAYS:-825}
mkdir -p "$dir"
umask 077

if [ ! -f "$dir/ca.pem" ]; then
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$dir/ca.key"
  openssl req -x509 -new -key "$dir/ca.key" -sha256 -days "$days" \
    -subj "/CN=homeward fleet CA" \
    -addext "basicConstraints=critical,CA:TRUE" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -out "$dir/ca.pem"
  echo "created the fleet CA: $dir/ca.pem (keep $dir/ca.key offline)"
fi

ext=$(mktemp)
trap 'rm -f "$ext" "$dir"/*.csr' EXIT
for name in "$@"; do
  case $name in
    */* | "" | .*) echo "bad name \`$name\`" >&2; exit 2 ;;
  esac
  if [ -f "$dir/$name.pem" ] && [ "${FORCE:-0}" != 1 ]; then
    echo "kept $dir/$name.pem"
    continue
  fi
  printf '%s\n' \
    "basicConstraints=critical,CA:FALSE" \
    "keyUsage=critical,digitalSignature" \
    "extendedKeyUsage=serverAuth,clientAuth" \
    "subjectAltName=$san" > "$ext"
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$dir/$name.key"
  openssl req -new -key "$dir/$name.key" -subj "/CN=$name" -out "$dir/$name.csr"
  openssl x509 -req -in "$dir/$name.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca.key" \
    -CAcreateserial -sha256 -days "$days" -extfile "$ext" -out "$dir/$name.pem" 2>/dev/null
  echo "created $dir/$name.pem"
done
