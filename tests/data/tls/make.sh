#!/bin/sh
# Regenerates the TEST-ONLY certificates of this folder (see README.md). Needs the openssl CLI.
# The CA's private key lives only in a temporary folder and is deleted: nothing else can be signed with it.
set -eu
cd "$(dirname "$0")"
days=36500  # about 100 years: the tests must not start failing when a certificate expires
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

openssl req -x509 -new -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -sha256 -days "$days" \
  -keyout "$tmp/ca.key" -out ca.pem -subj "/CN=av4ev test CA (not for use outside the tests)" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -addext "subjectKeyIdentifier=hash"

leaf() {  # leaf NAME SAN
  openssl req -new -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -sha256 \
    -keyout "$1.key" -out "$tmp/$1.csr" -subj "/CN=av4ev test caster $1"
  printf 'basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=serverAuth\nsubjectAltName=%s\nsubjectKeyIdentifier=hash\nauthorityKeyIdentifier=keyid\n' "$2" > "$tmp/$1.ext"
  openssl x509 -req -in "$tmp/$1.csr" -CA ca.pem -CAkey "$tmp/ca.key" -CAcreateserial -CAserial "$tmp/ca.srl" -days "$days" -sha256 \
    -extfile "$tmp/$1.ext" -out "$1.pem"
}
leaf server "IP:127.0.0.1,DNS:localhost"
leaf other-host "DNS:caster.invalid"
